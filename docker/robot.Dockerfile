# dhc robot image: ROS 2 Jazzy (apt) + planner_core + dhc_hardware + the ros2_ws workspace.
# One container runs ONE robot (docker/entrypoint.sh -> robot.launch.py), on real
# hardware by default; docker/compose.fake-team.yaml runs a fake team.
#
#   docker build -f docker/robot.Dockerfile -t dhc-robot .        # from the repository root
#
# Mirrors scripts/setup.sh with /opt/ros/jazzy sourced (README "Set-up"): a venv that
# sees the apt ROS packages, the pinned pip dependencies, planner_core and dhc_hardware,
# then a colcon build of ros2_ws. colcon itself is installed into the venv so that the
# node executables' shebang is the venv's python (which sees both the venv and apt ROS).
FROM ros:jazzy-ros-base

ARG DEBIAN_FRONTEND=noninteractive
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-venv python3-dev cmake g++ \
        ros-jazzy-rclpy ros-jazzy-common-interfaces ros-jazzy-visualization-msgs \
        ros-jazzy-rosidl-default-generators ros-jazzy-ament-cmake ros-jazzy-ament-cmake-python \
        ros-jazzy-rmw-fastrtps-cpp ros-jazzy-launch-ros ros-jazzy-ros2launch \
        ros-jazzy-irobot-create-msgs \
        python3-colcon-common-extensions \
        libusb-1.0-0 udev \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/dhc
# Dependency layers first (rebuilt only when the pins change).
COPY requirements/ requirements/
COPY planner_core/ planner_core/
COPY hardware/ hardware/
RUN python3 -m venv --system-site-packages .venv \
    && .venv/bin/python -m pip install --no-cache-dir 'pip>=23.2' \
    && .venv/bin/python -m pip install --no-cache-dir -c requirements/constraints.txt \
        colcon-core colcon-ros colcon-cmake colcon-python-setup-py

# The workspace and the set-up script (idempotent: installs the pins, planner_core and
# dhc_hardware editable, builds ros2_ws; ROS_DISTRO=jazzy selects the apt ROS path).
COPY scripts/ scripts/
COPY ros2_ws/src/ ros2_ws/src/
RUN bash -c '. /opt/ros/jazzy/setup.bash && scripts/setup.sh'

COPY docker/entrypoint.sh /usr/local/bin/dhc-entrypoint
RUN chmod +x /usr/local/bin/dhc-entrypoint
# Fast DDS profile without shared memory (UDPv4 only); compose.fake-team.yaml selects it
# with FASTRTPS_DEFAULT_PROFILES_FILE (containers on one host have separate /dev/shm).
COPY docker/fastdds_udp_only.xml /opt/dhc/docker/fastdds_udp_only.xml

# The robot's devices are passed in with --device (see docs/deployment.md); the run
# directory (params, bags, world truth) is a volume. `ros2 launch` runs the launch files
# under the system Python, which does not see the venv: they import only the standard
# library, PyYAML and the workspace's launch helpers, and check / build the policy bundle
# with the venv's dhc-plan (DHC_PLAN).
ENV DHC_ROOT=/opt/dhc \
    DHC_PLAN=/opt/dhc/.venv/bin/dhc-plan \
    DHC_RUN_DIR=/var/lib/dhc/run \
    DHC_USE_FAKE_HARDWARE=false \
    DHC_CREATE_PORT=/dev/dhc_create \
    DHC_SERVO_PORT=/dev/dhc_servo \
    RMW_IMPLEMENTATION=rmw_fastrtps_cpp
VOLUME ["/var/lib/dhc"]
ENTRYPOINT ["/usr/local/bin/dhc-entrypoint"]
CMD ["robot"]
