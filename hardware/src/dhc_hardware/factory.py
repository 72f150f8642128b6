"""The one place where ``use_fake_hardware`` selects real or fake hardware.

The ROS nodes pass their parameters (plain dicts) here and get drivers back; they never
construct transports or backends themselves.

* Serial devices (Create, pan servo): the driver code is the same in both modes. With
  real hardware ``port`` is the USB serial adapter (e.g. ``/dev/ttyUSB0``); with fake
  hardware it is the pty link of the simulator that the fake world hosts, so the real
  driver code is what runs (and what the tests exercise).
* Stereo cameras: real hardware uses the GenICam/harvesters backend (Flea3 through a
  GenTL producer) or the OpenCV backend (UVC); fake hardware uses the synthetic renderer.
"""
from .errors import HardwareConfigError


def _require(params, key):
    if key not in params:
        raise HardwareConfigError(f"{key}: parameter missing")
    return params[key]


def open_servo_driver(params):
    """A connected :class:`~dhc_hardware.servo.driver.PanServoDriver`.

    Parameters
    ----------
    params : dict
        ``port``, ``baud``, ``servo_id``, ``timeout_s``, ``retries``, ``min_angle_rad``,
        ``max_angle_rad``, ``zero_offset_counts``, ``eeprom_policy`` (see the
        servo_driver node README). The port is opened exclusively, with the FTDI latency
        timer lowered where allowed.
    """
    from .servo.control_table import DEFAULT_ZERO_OFFSET_COUNTS
    from .servo.driver import PanServoDriver
    from .servo.transport import serial_transport
    transport = serial_transport(_require(params, "port"), baud=int(params.get("baud", 57600)),
                                 timeout=min(0.01, float(params.get("timeout_s", 0.05))))
    try:
        return PanServoDriver(transport, servo_id=int(params.get("servo_id", 1)),
                              timeout_s=float(params.get("timeout_s", 0.05)),
                              retries=int(params.get("retries", 3)),
                              min_angle_rad=float(params.get("min_angle_rad", -3.141592653589793)),
                              max_angle_rad=float(params.get("max_angle_rad", 3.141592653589793)),
                              zero_offset_counts=int(params.get("zero_offset_counts", DEFAULT_ZERO_OFFSET_COUNTS)),
                              eeprom_policy=str(params.get("eeprom_policy", "normalise")))
    except Exception:
        transport.close()
        raise


def open_servo_supervisor(params):
    """A :class:`~dhc_hardware.servo.supervisor.PanServoSupervisor` over
    :func:`open_servo_driver` (not connected yet: call ``connect()``).

    Parameters
    ----------
    params : dict
        :func:`open_servo_driver`'s, plus ``profile_velocity_rad_s``,
        ``health_check_period_s``, ``reconnect_period_s``.
    """
    from .servo.supervisor import PanServoSupervisor
    profile = params.get("profile_velocity_rad_s")
    return PanServoSupervisor(lambda: open_servo_driver(params),
                              profile_velocity_rad_s=None if profile is None else float(profile),
                              health_check_period_s=float(params.get("health_check_period_s", 0.5)),
                              reconnect_period_s=float(params.get("reconnect_period_s", 1.0)))


def open_create_driver(params, on_sensor_state=None):
    """A started :class:`~dhc_hardware.create.driver.CreateDriver` (it connects in the background).

    Parameters
    ----------
    params : dict
        ``port``, ``model`` (create2 | create1), ``baud`` (0 = model default),
        ``deadman_timeout_s``, ``max_speed_mps``, ``max_wheel_speed_mm_s``,
        ``reconnect_period_s``, ``feedback_timeout_s``, ``auto_resume_safe``,
        ``auto_resume_delay_s``, ``angle_read_period_s`` (see the create_driver node README).
    on_sensor_state : callable, optional
        Called with every decoded sensor frame, in the driver thread.
    """
    from .create.driver import CreateDriver
    from .create.protocol import DEFAULT_BAUD
    from .create.transport import serial_transport_factory
    model = params.get("model", "create2")
    baud = int(params.get("baud", 0)) or DEFAULT_BAUD[model]
    factory = serial_transport_factory(_require(params, "port"), baud=baud)
    driver = CreateDriver(
        factory, model=model,
        deadman_timeout_s=float(params.get("deadman_timeout_s", 0.2)),
        max_speed_mps=float(params.get("max_speed_mps", 0.5)),
        max_wheel_speed_mm_s=int(params.get("max_wheel_speed_mm_s", 500)),
        reconnect_period_s=float(params.get("reconnect_period_s", 0.5)),
        feedback_timeout_s=float(params.get("feedback_timeout_s", 0.25)),
        auto_resume_safe=bool(params.get("auto_resume_safe", False)),
        auto_resume_delay_s=float(params.get("auto_resume_delay_s", 1.0)),
        angle_read_period_s=float(params.get("angle_read_period_s", 1.0)),
        baud=baud, on_sensor_state=on_sensor_state)
    return driver.start()


def stereo_calibration(params):
    """Calibration of the (downsampled) stereo pair a robot uses.

    ``calibration_dir`` with ``left.yaml`` / ``right.yaml`` (ROS camera_info files at the
    native resolution) when given, else an ideal distortion-free pair of
    ``ideal_width`` x ``ideal_height`` px, ``ideal_fov_deg`` and ``ideal_baseline_m`` (the
    fake robots' cameras); then scaled by ``downsample``.

    Returns
    -------
    dhc_hardware.camera.calibration.StereoCalibration
    """
    import pathlib

    from .camera.calibration import StereoCalibration
    cdir = params.get("calibration_dir", "")
    if cdir:
        cdir = pathlib.Path(cdir)
        calib = StereoCalibration.from_ros_yaml(cdir / "left.yaml", cdir / "right.yaml")
    else:
        calib = StereoCalibration.ideal(int(params.get("ideal_width", 1280)), int(params.get("ideal_height", 1024)),
                                        float(params.get("ideal_fov_deg", 60.0)),
                                        float(params.get("ideal_baseline_m", 0.12)))
    factor = int(params.get("downsample", 1))
    return calib.scaled(factor) if factor > 1 else calib


def open_stereo_capture(params, balls=None, pose_source=None, calibration=None):
    """The stereo capture backend selected by ``use_fake_hardware`` and ``backend``.

    Parameters
    ----------
    params : dict
        stereo_driver parameters (see its README).
    balls : list of (id, colour name, (x, y, z)), optional
        Fake hardware only: the fake world's landmarks.
    pose_source : callable, optional
        Fake hardware only: ``() -> RigPose``, the true rig pose.
    calibration : StereoCalibration, optional
        Fake hardware only: the rectified pair to render (default :func:`stereo_calibration`).

    Returns
    -------
    dhc_hardware.camera.StereoCapture
        Not yet opened.
    """
    if params.get("use_fake_hardware", False):
        from .camera.synthetic import SyntheticStereoCapture
        from .vision.colors import default_color_table
        from .vision.renderer import SyntheticStereoRenderer
        if balls is None or pose_source is None:
            raise HardwareConfigError("fake stereo capture needs the world's balls and a pose source")
        calib = calibration if calibration is not None else stereo_calibration(params)
        table = default_color_table()
        try:
            colors = [table[c].bgr for _, c, _ in balls]
        except KeyError as exc:
            raise HardwareConfigError(f"balls: colour {exc.args[0]!r} not in the colour table "
                                      f"{table.names}") from None
        renderer = SyntheticStereoRenderer(calib.rectified_camera(), [b[0] for b in balls], colors,
                                           [b[2] for b in balls],
                                           supersample=int(params.get("render_supersample", 8)),
                                           noise_sigma=float(params.get("render_noise_sigma", 1.5)),
                                           seed=int(params.get("seed", 0)))
        return SyntheticStereoCapture(renderer, pose_source, seed=int(params.get("seed", 0)))
    backend = params.get("backend", "genicam")
    downsample = int(params.get("downsample", 1))
    timeout = float(params.get("timeout_s", 1.0))
    if backend == "genicam":
        from .camera.genicam import GenICamStereoCapture
        return GenICamStereoCapture(_require(params, "cti_path"), _require(params, "left_serial"),
                                    _require(params, "right_serial"), timeout_s=timeout, downsample=downsample)
    if backend == "opencv":
        from .camera.opencv_capture import OpenCVStereoCapture
        return OpenCVStereoCapture(_require(params, "left_device"), params.get("right_device"),
                                   timeout_s=timeout, downsample=downsample)
    raise HardwareConfigError(f"backend: {backend!r} is not one of genicam, opencv")
