# A fake dhc team in containers: the fake world (simulated Creates, servos, motion capture,
# ground truth; plus the mission markers and the bag recorder) and one container per
# robot running that robot's real driver / estimation / navigation / auction nodes.
#
#   docker compose -f docker/compose.fake-team.yaml up --build
#   docker compose -f docker/compose.fake-team.yaml run --rm world replay /var/lib/dhc/run/<bag> --robot r1
#
# All containers use the host network and one ROS domain (ROS_DOMAIN_ID, default 42), so
# DDS discovery works as between processes of one machine. Each container has its own
# /dev/shm, so Fast DDS' shared-memory transport (which it picks for peers on the same
# host) would carry no data between them: the Fast DDS profile docker/fastdds_udp_only.xml
# turns it off and all traffic goes over UDP (chosen over `ipc: host`, which would share
# the host's IPC namespace and /dev/shm with every container). Do not set
# ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST here: rmw_fastrtps then configures its own
# transports, shared memory included, over the profile. The run directory (bundle,
# params, fake device links, bags, world_truth.json) is a shared volume; the simulated
# serial devices are ptys created by the world container, so every container binds the
# host's /dev/pts to open them. Not built or run in CI (no Docker engine there).
name: dhc-fake-team

x-dhc: &dhc
  image: dhc-robot:latest
  build:
    context: ..
    dockerfile: docker/robot.Dockerfile
  network_mode: host
  volumes:
    - dhc-run:/var/lib/dhc
    - /dev/pts:/dev/pts

x-env: &env
  ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-42}"
  RMW_IMPLEMENTATION: rmw_fastrtps_cpp
  FASTRTPS_DEFAULT_PROFILES_FILE: /opt/dhc/docker/fastdds_udp_only.xml
  DHC_TEAM_FILE: /opt/dhc/ros2_ws/src/dhc_bringup/config/lab_fake_team.yaml
  DHC_RUN_DIR: /var/lib/dhc/run
  DHC_USE_FAKE_HARDWARE: "true"

services:
  world:
    <<: *dhc
    command: ["world"]
    environment:
      <<: *env
      DHC_RECORD: "${DHC_RECORD:-true}"
      DHC_VISUALIZE: "true"
      DHC_FOXGLOVE: "${DHC_FOXGLOVE:-false}"
    healthcheck:
      # ready once the bundle is built and every robot's simulated devices exist
      test: ["CMD-SHELL", "test -f /var/lib/dhc/run/bundle/manifest.json && test -e /var/lib/dhc/run/dev/r1_create && test -e /var/lib/dhc/run/dev/r2_servo"]
      interval: 5s
      timeout: 3s
      retries: 120
      start_period: 30s

  r1:
    <<: *dhc
    command: ["robot"]
    environment:
      <<: *env
      DHC_ROBOT: r1
      DHC_BUNDLE: /var/lib/dhc/run/bundle
    depends_on:
      world:
        condition: service_healthy

  r2:
    <<: *dhc
    command: ["robot"]
    environment:
      <<: *env
      DHC_ROBOT: r2
      DHC_BUNDLE: /var/lib/dhc/run/bundle
    depends_on:
      world:
        condition: service_healthy

volumes:
  dhc-run: {}
