"""Replay one robot's recorded sensing through its LandmarkEstimator, headless.

Two modes:

* **images**: the recorded ``stereo/{left,right}/image_raw`` pairs (paired by identical
  stamps, in the order they completed) with the ``mocap/pose`` and ``joint_states`` pan
  angle in effect at the pair's stamp go through detection, bias correction,
  triangulation and the Kalman filters (:meth:`LandmarkEstimator.process_pair`). The
  lookup is the node's (:class:`StampedHistory`: newest sample not after the stamp);
  by default over every recorded sample, because the recorder may receive a pose after
  the images that the node had already received (each topic arrives on its own);
* **observations**: the recorded ``landmarks/observations`` (already triangulated) are
  fused again: :meth:`LandmarkEstimator.process_observation`.

The result is compared with the last recorded ``landmarks/estimates`` of the robot.

Topics are mapped by :mod:`dhc_replay.topics` (namespace, per-input names, absolute
topics); images may be raw or ``CompressedImage``; the pan angle is the ``pan_joint``
entry of ``joint_states`` (by name, :func:`pan_from_joint_state`, as the node takes it).
Without a calibration in the parameters, the camera is the bag's ``camera_info``.
Anything the replay had to assume (no params file, a ``camera_info`` that contradicts
the parameters, no observation fused, ...) is a warning in :attr:`ReplayResult.warnings`.
"""
import collections
import dataclasses
import math
import time

import numpy as np
from dhc_hardware.errors import HardwareConfigError

from .bag_reader import BagFormatError, BagReader, Damage
from dhc_triangulation.estimator import StampedHistory, pan_from_joint_state, stamp_ns, yaw_of  # noqa: F401 (API)

from .estimator_setup import (build_estimator, calibration_difference, calibration_from_camera_info,
                              priors_from_bundle, priors_from_estimates, resolve_run_params)
from .decisions import RobotDecisions
from .differences import InputSamples, fused_of_observation, pair_differences, quaternion_matrix  # noqa: F401 (API)
from .pairs import image_array, image_pairs, robot_ready_ns  # noqa: F401 (API)
from .topics import DEFAULT_TOPICS, TopicMap, collect, select_robot, topics_of_type  # noqa: F401 (API)

#: Topic suffixes under a robot namespace (``/<robot>/<suffix>``), the defaults of :class:`TopicMap`.
TOPICS = DEFAULT_TOPICS
_KIND_OF_SUFFIX = {v: k for k, v in TOPICS.items()}


def split_topic(topic):
    """``(robot, kind)`` of ``/<robot>/<suffix>`` for the suffixes in :data:`TOPICS`, else None."""
    parts = topic.strip("/").split("/", 1)
    if len(parts) == 2 and parts[1] in _KIND_OF_SUFFIX:
        return parts[0], _KIND_OF_SUFFIX[parts[1]]
    return None


def estimates_of_message(msg):
    """``{id: dict}`` of a decoded LandmarkEstimateArray."""
    return {int(e.landmark_id): {"id": int(e.landmark_id), "color": str(e.color),
                                 "mean": [float(e.position.x), float(e.position.y), float(e.position.z)],
                                 "covariance": [float(v) for v in e.covariance],
                                 "n_observations": int(e.n_observations), "observers": [str(o) for o in e.observers]}
            for e in msg.estimates}


def estimates_of_estimator(estimator):
    """``{id: dict}`` of a LandmarkEstimator's filters (same keys as :func:`estimates_of_message`)."""
    return {int(i): {"id": int(i), "color": c, "mean": [float(v) for v in m],
                     "covariance": [float(v) for v in cov.ravel()], "n_observations": int(n),
                     "observers": list(obs)}
            for i, c, m, cov, n, obs in estimator.estimates()}


@dataclasses.dataclass
class ReplayResult:
    """What a replay produced (see :func:`replay_bag`); :meth:`as_dict` is JSON-ready."""

    bag: str
    robot: str
    mode: str
    params_source: str
    priors_source: str
    estimates: dict
    recorded: dict | None
    pairs: int = 0
    fused: int = 0
    rejected: dict = dataclasses.field(default_factory=dict)
    skipped: dict = dataclasses.field(default_factory=dict)
    messages_read: int = 0
    decode_errors: int = 0
    damage: list = dataclasses.field(default_factory=list)
    wall_s: float = 0.0
    fuse_s: float = 0.0
    namespace: str = ""
    topics: dict = dataclasses.field(default_factory=dict)
    camera_source: str = ""
    warnings: list = dataclasses.field(default_factory=list)
    pair_differences: list = dataclasses.field(default_factory=list)
    decision_records: int = 0          # the robot's landmarks/pair_decisions records in the bag
    decision_gaps: int = 0             # records missing from their sequence (lost by the recorder)

    @property
    def observations_per_s(self):
        """Fused observations per second of the whole replay (read + decode + fuse)."""
        return self.fused / self.wall_s if self.wall_s > 0 else math.nan

    def differences(self):
        """Largest |replayed - recorded| of the means (m) and covariances (m^2), ids whose
        observation counts or observers differ, ids missing on either side."""
        if self.recorded is None:
            return None
        mean_d, cov_d, counts, missing = 0.0, 0.0, [], []
        for lid in sorted(set(self.estimates) | set(self.recorded)):
            a, b = self.estimates.get(lid), self.recorded.get(lid)
            if a is None or b is None:
                missing.append(lid)
                continue
            mean_d = max(mean_d, float(np.max(np.abs(np.subtract(a["mean"], b["mean"])))))
            cov_d = max(cov_d, float(np.max(np.abs(np.subtract(a["covariance"], b["covariance"])))))
            if a["n_observations"] != b["n_observations"] or a["observers"] != b["observers"]:
                counts.append(lid)
        return {"max_mean_diff_m": mean_d, "max_cov_diff_m2": cov_d, "count_mismatch_ids": counts,
                "missing_ids": missing}

    def matches_recorded(self, tol=1e-9):
        """Whether the replay reproduces the last recorded estimates within ``tol``."""
        d = self.differences()
        return bool(d is not None and d["max_mean_diff_m"] <= tol and d["max_cov_diff_m2"] <= tol
                    and not d["count_mismatch_ids"] and not d["missing_ids"])

    def as_dict(self):
        return {
            "bag": self.bag, "robot": self.robot, "mode": self.mode,
            "params_source": self.params_source, "priors_source": self.priors_source,
            "estimates": [self.estimates[k] for k in sorted(self.estimates)],
            "recorded_estimates_found": self.recorded is not None,
            "comparison": self.differences(),
            "matches_recorded_1e-9": self.matches_recorded(),
            "pairs": self.pairs, "fused_observations": self.fused,
            "rejected": dict(self.rejected), "skipped": dict(self.skipped),
            "messages_read": self.messages_read, "decode_errors": self.decode_errors,
            "damage": [d.as_dict() for d in self.damage],
            "wall_s": self.wall_s, "fuse_s": self.fuse_s,
            "observations_per_s": self.observations_per_s,
            "namespace": self.namespace, "topics": dict(self.topics), "camera_source": self.camera_source,
            "warnings": list(self.warnings), "pair_differences": list(self.pair_differences),
            "decision_records": self.decision_records, "decision_gaps": self.decision_gaps,
        }


class _Decoder:
    """Decodes messages, turning bad ones into Damage records."""

    def __init__(self, reader, result):
        self.reader, self.result = reader, result

    def __call__(self, msg):
        try:
            return self.reader.decode(msg)
        except BagFormatError as exc:
            self.result.decode_errors += 1
            self.reader.damage.append(Damage(msg.file, msg.offset, self.reader.messages_read, "bad_message",
                                             str(exc)))
            return None


def _priors(bundle, params, estimates, decode):
    """Priors from an explicit bundle, else the params' bundle, else a prior-only message."""
    errors = []
    for path, explicit in ((bundle, True), (params.get("bundle_path") or None, False)):
        if not path:
            continue
        try:
            return priors_from_bundle(path)
        except Exception as exc:  # BundleError, missing loader, missing directory
            if explicit:
                raise
            errors.append(f"bundle_path {path}: {exc}")
    for _, raw in estimates:
        msg = decode(raw)
        if msg is None:
            continue
        if any(int(e.n_observations) for e in msg.estimates):
            break
        pri = priors_from_estimates(msg)
        if pri is not None:
            return pri
    raise HardwareConfigError("bundle: no usable bundle (" + ("; ".join(errors) or "none given")
                              + ") and no prior-only landmarks/estimates message in the bag; give --bundle")


def _last_estimates(estimates, decode):
    for _, raw in reversed(estimates):
        msg = decode(raw)
        if msg is not None:
            return estimates_of_message(msg)
    return None


class _Pacer:
    """Sleeps so that items are processed at their recorded pace (``rate="recorded"``)."""

    def __init__(self, rate, sleep, clock=time.monotonic):
        if rate not in ("recorded", "max"):
            raise HardwareConfigError(f"rate: {rate!r} is not 'recorded' or 'max'")
        self.active = rate == "recorded"
        self.sleep, self.clock = sleep, clock
        self.t0_bag = self.t0_wall = None

    def wait(self, log_time_ns):
        if not self.active:
            return
        now = self.clock()
        if self.t0_bag is None:
            self.t0_bag, self.t0_wall = log_time_ns, now
            return
        delay = self.t0_wall + (log_time_ns - self.t0_bag) * 1e-9 - now
        if delay > 0:
            self.sleep(delay)


@dataclasses.dataclass(frozen=True)
class BagSource:
    """A bag read once: its reader (schemas, damage) and its messages by topic."""

    reader: object
    by_topic: dict


def read_bag(bag):
    """Read ``bag`` (directory or storage file) once, for one or several :func:`replay_bag` calls.

    Raises
    ------
    BagFormatError
        No such bag / no storage file.
    """
    reader = BagReader(bag)
    return BagSource(reader, collect(reader))


def replay_bag(bag, robot=None, bundle=None, params_file=None, overrides=None, rate="max",
               observations_only=False, pose_lookup="stamp", sleep=time.sleep, namespace=None,
               topic_map=None, pan_joint=None, run_dir=None, camera="auto", source=None,
               clock=time.monotonic):
    """Replay one robot of a bag through its LandmarkEstimator.

    Parameters
    ----------
    bag : path-like
        Bag directory or storage file (``.mcap``, ``.db3``, optionally ``.zstd``).
    robot : str, optional
        Robot name: params file ``<robot>__triangulation_kf.yaml``, observer id and, unless
        ``namespace`` is given, the namespace of its topics (default: the only robot in the bag).
    bundle : path-like, optional
        Policy bundle for the priors (default: the params' ``bundle_path``, else a
        prior-only estimates message in the bag).
    params_file : path-like, optional
        ``triangulation_kf`` parameters (default: ``RUN_DIR/params/<robot>__triangulation_kf.yaml``
        of ``run_dir`` or next to the bag, else the node defaults, with a warning).
    overrides : dict, optional
        Parameter values that win over the file.
    rate : {"max", "recorded"}
    sleep, clock : callable, optional
        ``sleep(seconds)`` and ``clock() -> seconds`` of the ``"recorded"`` pace
        (default ``time.sleep``, ``time.monotonic``).
    observations_only : bool
        Replay the recorded observations even if the bag has images.
    pose_lookup : {"stamp", "recorded"}
        Pose / pan of a pair, looked up like the node does (newest sample not after the
        pair's stamp) among every sample of the bag ("stamp": what the node had received
        by then, since samples stamped before an image were published before it), or only
        among the samples the recorder received before the pair ("recorded").
    namespace : str, optional
        Namespace of the robot's topics (``""``: none; default ``/<robot>``).
    topic_map : TopicMap, optional
        Topic names of the inputs (relative to the namespace, or absolute).
    pan_joint : str, optional
        Name of the pan joint in ``joint_states`` (default: the parameters' ``pan_joint``).
    run_dir : path-like, optional
        Run directory with ``params/`` (default: the one the bag is in).
    camera : {"auto", "params", "bag"}
        Camera of the images: ``auto`` = the parameters' calibration when a params file or
        ``calibration_dir`` gives one, else the bag's ``camera_info``; ``params``; ``bag``.
    source : BagSource, optional
        The bag already read (:func:`read_bag`), to replay several robots of one bag
        without reading it again; ``messages_read`` and ``damage`` are then the whole bag's.

    Returns
    -------
    ReplayResult

    Raises
    ------
    BagFormatError
        No such bag / no storage file.
    HardwareConfigError
        No robot / nothing to replay / bad parameters or priors.
    """
    if pose_lookup not in ("stamp", "recorded"):
        raise HardwareConfigError(f"pose_lookup: {pose_lookup!r} is not 'stamp' or 'recorded'")
    if camera not in ("auto", "params", "bag"):
        raise HardwareConfigError(f"camera: {camera!r} is not 'auto', 'params' or 'bag'")
    pacer = _Pacer(rate, sleep, clock)
    t_start = time.perf_counter()
    if source is None:
        source = read_bag(bag)
    reader, by_topic = source.reader, source.by_topic
    sel = select_robot(by_topic, robot, namespace, topic_map)
    kinds = sel.kinds
    has_images = bool(kinds.get("left")) and bool(kinds.get("right"))
    if has_images and not observations_only:
        mode = "images"
    elif kinds.get("observations"):
        mode = "observations"
    else:
        missing = [sel.topics[k] for k in ("left", "right", "observations") if not kinds.get(k)]
        raise HardwareConfigError(f"robot {sel.robot}: no image pairs or observations in the bag (no messages on "
                                  f"{', '.join(missing)}; image topics in the bag: "
                                  f"{topics_of_type(by_topic, 'sensor_msgs/msg/Image') or 'none'})")
    result = ReplayResult(str(bag), sel.robot, mode, "", "", {}, None, namespace=sel.namespace,
                          topics={k: v for k, v in sel.topics.items() if kinds.get(k)})
    decode = _Decoder(reader, result)
    if not sel.robot:                      # no namespace and no --robot: the name the robot recorded
        for kind in ("estimates", "observations"):
            msg = _first(kinds, kind, decode)
            if msg is not None and str(msg.robot_id):
                sel.robot = result.robot = str(msg.robot_id)
                break
        else:
            raise HardwareConfigError("robot: the topics have no namespace and the bag records no robot_id; "
                                      "name the robot with --robot")
    rp = resolve_run_params(bag, sel.robot, params_file, overrides, run_dir)
    params, result.params_source = rp.params, rp.source
    result.warnings += rp.warnings
    if pan_joint:
        params["pan_joint"] = pan_joint
    priors = _priors(bundle, params, kinds.get("estimates", []), decode)
    result.priors_source = priors.source
    calibration = None
    if mode == "images":
        calibration, result.camera_source = _camera(params, rp.path is not None, kinds, decode, camera,
                                                    result.warnings, sel.topics)
    setup = build_estimator(params, priors, with_pipeline=(mode == "images"), calibration=calibration)
    t_fuse = time.perf_counter()
    if mode == "images":
        _check_inputs(kinds, decode, params["pan_joint"], sel.topics, by_topic, result.warnings)
        _replay_images(setup, kinds, decode, result, pacer, pose_lookup)
    else:
        for _, raw in kinds["observations"]:
            msg = decode(raw)
            if msg is None:
                continue
            pacer.wait(raw.log_time_ns)
            out = setup.estimator.process_observation(fused_of_observation(msg))
            result.fused += len(out.fused)
    result.fuse_s = time.perf_counter() - t_fuse
    result.rejected = dict(setup.estimator.rejections)
    result.estimates = estimates_of_estimator(setup.estimator)
    result.recorded = _last_estimates(kinds.get("estimates", []), decode)
    if result.fused == 0:
        why = f"; skipped pairs: {dict(sorted(result.skipped.items()))}" if result.skipped else ""
        rej = f"; rejected: {dict(sorted(result.rejected.items()))}" if result.rejected else ""
        result.warnings.append(f"0 observations fused ({result.pairs} pairs processed{why}{rej})")
    result.messages_read = reader.messages_read
    result.damage = list(reader.damage)
    result.wall_s = time.perf_counter() - t_start
    return result


def _first(kinds, kind, decode):
    for _, raw in kinds.get(kind, []):
        msg = decode(raw)
        if msg is not None:
            return msg
    return None


def _camera(params, have_params_file, kinds, decode, choice, warnings, topics):
    """The calibration to use (None: the parameters') and a description of it."""
    from dhc_hardware.errors import HardwareError
    from dhc_hardware.factory import stereo_calibration
    left, right = _first(kinds, "left_info", decode), _first(kinds, "right_info", decode)
    bag_cal, bag_err = None, ""
    if left is not None and right is not None:
        try:
            bag_cal = calibration_from_camera_info(left, right, f"{topics['left_info']} / {topics['right_info']}")
        except (HardwareError, ValueError) as exc:
            bag_err = f"the bag's camera_info is not usable: {exc}"
    else:
        bag_err = f"no camera_info in the bag ({topics['left_info']}, {topics['right_info']})"
    params_given = have_params_file or bool(params.get("calibration_dir"))
    if choice == "bag" or (choice == "auto" and not params_given):
        if bag_cal is not None:
            return bag_cal, f"camera_info of the bag ({topics['left_info']}, {topics['right_info']})"
        if choice == "bag":
            raise HardwareConfigError(f"camera: {bag_err}")
        warnings.append(f"{bag_err}: the default camera of the node's parameters is used "
                        f"({params['ideal_width']}x{params['ideal_height']} px, {params['ideal_fov_deg']} deg, "
                        f"downsample {params['downsample']})")
        return None, "node default parameters (ideal camera)"
    own = stereo_calibration(params)
    what = f"calibration_dir {params['calibration_dir']}" if params.get("calibration_dir") else \
        "ideal camera of the parameters"
    if bag_cal is not None:
        diff = calibration_difference(own, bag_cal)
        if diff:
            warnings.append(f"the bag's camera_info disagrees with the parameters' camera ({what}): {diff} "
                            f"(bag vs parameters); the parameters are used (--camera bag uses the bag's)")
    return None, what


def _check_inputs(kinds, decode, pan_joint, topics, by_topic, warnings):
    """Warn about inputs that make every pair unusable, naming the cause."""
    if not kinds.get("pose"):
        warnings.append(f"no messages on {topics['pose']} (pose topics in the bag: "
                        f"{topics_of_type(by_topic, 'geometry_msgs/msg/PoseStamped') or 'none'}; map with --pose)")
    if not kinds.get("joints"):
        warnings.append(f"no messages on {topics['joints']} (joint_states topics in the bag: "
                        f"{topics_of_type(by_topic, 'sensor_msgs/msg/JointState') or 'none'}; map with --joint-states)")
        return
    names = set()
    for _, raw in kinds["joints"]:
        msg = decode(raw)
        if msg is None:
            continue
        if pan_from_joint_state(msg.name, msg.position, pan_joint) is not None:
            return
        names.update(str(n) for n in msg.name)
    warnings.append(f"{topics['joints']}: no joint named {pan_joint!r} (joints: {sorted(names)}); "
                    f"name the pan joint with --pan-joint")


def _replay_images(setup, kinds, decode, result, pacer, pose_lookup):
    """Feed poses, pan angles and images into the node's stamped histories; process each pair."""
    skipped = collections.Counter()
    fused_at = {}
    skipped_at = {}
    ready_ns = robot_ready_ns(kinds, decode, setup.params)
    delays = {}
    fused_by_robot = set()
    for _, raw in kinds.get("observations", []):
        msg = decode(raw)
        if msg is not None:
            fused_by_robot.add(stamp_ns(msg.header))
    decisions = RobotDecisions(kinds.get("decisions", []), decode)
    result.decision_records = len(decisions.by_stamp)
    result.decision_gaps = decisions.gaps
    for key, left, right, pose, pan in image_pairs(setup, kinds, decode, skipped, pacer, pose_lookup,
                                                   skipped_at=skipped_at, robot_ready_ns=ready_ns,
                                                   input_delays=delays, fused_by_robot=fused_by_robot,
                                                   decisions=decisions):
        out = setup.estimator.process_pair(left, right, pose, pan, key)
        result.pairs += 1
        result.fused += len(out.fused)
        fused_at[key] = list(out.fused)
    result.skipped = dict(skipped)
    samples = InputSamples(kinds, decode, setup.params.get("pan_joint", "pan_joint"))
    result.pair_differences = pair_differences(kinds, decode, fused_at, skipped_at, delays,
                                               float(setup.params.get("input_wait_s", math.inf)) * 1e9,
                                               samples=samples, rig_of=setup.estimator.rig_pose,
                                               decisions=decisions)
