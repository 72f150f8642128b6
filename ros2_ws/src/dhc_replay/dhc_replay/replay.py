"""``dhc-replay BAG``: replay a recorded run through the robot's LandmarkEstimator, headless.

Reads a rosbag2 bag (MCAP or SQLite3, any compression) written by ``bag_recorder``,
``ros2 bag record`` or rosbags, re-runs one robot's landmark estimation on the recorded
image pairs (raw or CompressedImage; or, with ``--observations-only`` / a bag without
images, on the recorded observations) with the parameters of the run
(``RUN_DIR/params/<robot>__triangulation_kf.yaml`` of ``--run-dir`` or next to the bag)
as fast as possible or at the recorded rate, prints the final estimates, how they compare
with the last recorded ``landmarks/estimates``, the throughput and any damage found in
the bag (a truncated or corrupted bag is read up to the damage).

Exit status: 0 replayed and (when the bag has recorded estimates) reproduced within
``--tolerance``; 1 replayed but the bag is damaged or the estimates differ; 2 nothing
could be replayed (bad arguments, no bag, no robot, no priors); 3 replayed, but on
assumptions (no params file, a camera_info that contradicts the parameters, 0
observations fused, ...; see the warnings) and ``--allow-defaults`` was not given.
"""
import argparse
import json
import logging
import math
import sys

import yaml

logger = logging.getLogger(__name__)


def parse_args(argv=None):
    p = argparse.ArgumentParser(prog="dhc-replay", description=__doc__.splitlines()[0])
    p.add_argument("bag", nargs="?", help="bag directory (metadata.yaml + .mcap/.db3) or one storage file "
                                         "(default with --run-dir: RUN_DIR/bag)")
    p.add_argument("--robot", help="robot name: params file, observer id and (unless --namespace) the "
                                   "namespace of its topics (default: the only robot in the bag)")
    p.add_argument("--namespace", help="namespace of the robot's topics; '' for none (default: /ROBOT)")
    p.add_argument("--run-dir", help="run directory: params/<robot>__triangulation_kf.yaml and the files its "
                                     "relative paths name (default: the directory the bag is in)")
    g = p.add_argument_group("topics (relative: under the namespace; absolute: as given)")
    for kind, flag in (("left", "--left-image"), ("right", "--right-image"), ("left_info", "--left-info"),
                       ("right_info", "--right-info"), ("pose", "--pose"), ("joints", "--joint-states"),
                       ("observations", "--observations"), ("estimates", "--estimates"),
                       ("decisions", "--pair-decisions")):
        from .topics import DEFAULT_TOPICS
        g.add_argument(flag, dest=f"topic_{kind}", metavar="TOPIC",
                       help=f"default {DEFAULT_TOPICS[kind]} (Image or CompressedImage for images)"
                       if kind in ("left", "right") else f"default {DEFAULT_TOPICS[kind]}")
    p.add_argument("--pan-joint", help="name of the pan joint in joint_states (default: the parameters' pan_joint)")
    p.add_argument("--camera", choices=("auto", "params", "bag"), default="auto",
                   help="camera of the images: the parameters' calibration if a params file or calibration_dir "
                        "gives one, else the bag's camera_info (auto, default); params; bag")
    p.add_argument("--allow-defaults", action="store_true",
                   help="exit 0 even if the replay had to assume something (see the warnings)")
    p.add_argument("--bundle", help="policy bundle with the landmark priors (default: the run's "
                                    "bundle_path, else the priors recorded in the bag)")
    p.add_argument("--params", help="triangulation_kf parameter file (default: RUN_DIR/params/"
                                    "<robot>__triangulation_kf.yaml next to the bag)")
    p.add_argument("-p", "--param", action="append", default=[], metavar="NAME=VALUE",
                   help="override one triangulation_kf parameter (value parsed as YAML); repeatable")
    p.add_argument("--rate", choices=("max", "recorded"), default="max",
                   help="as fast as possible (default) or at the recorded pace")
    p.add_argument("--observations-only", action="store_true",
                   help="fuse the recorded observations even if the bag has images")
    p.add_argument("--pose-lookup", choices=("stamp", "recorded"), default="stamp",
                   help="pose/pan of a pair: newest stamped at or before it among every sample of the bag "
                        "(default), or only among those recorded before the pair")
    p.add_argument("--tolerance", type=float, default=1e-9,
                   help="largest accepted difference to the recorded estimates [m, m^2] (default 1e-9)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    return p.parse_args(argv)


def _overrides(items):
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise ValueError(f"-p {item!r}: expected NAME=VALUE")
        out[name] = yaml.safe_load(value)
    return out


def format_result(result, tolerance):
    """Human-readable report of a :class:`dhc_replay.engine.ReplayResult`."""
    lines = [f"bag {result.bag}, robot {result.robot} (namespace {result.namespace or 'none'}), mode {result.mode}",
             f"parameters: {result.params_source}", f"priors: {result.priors_source}",
             f"topics: {', '.join(f'{k}={v}' for k, v in sorted(result.topics.items()))}"]
    if result.camera_source:
        lines.append(f"camera: {result.camera_source}")
    lines += [
             f"{'landmark':>8} {'color':>8} {'obs':>4} {'x [m]':>9} {'y [m]':>9} {'z [m]':>9} {'3sigma [cm]':>11}"]
    for lid in sorted(result.estimates):
        e = result.estimates[lid]
        trace = sum(e["covariance"][k] for k in (0, 4, 8))
        lines.append(f"{lid:>8} {e['color']:>8} {e['n_observations']:>4} {e['mean'][0]:>9.4f} {e['mean'][1]:>9.4f} "
                     f"{e['mean'][2]:>9.4f} {300 * math.sqrt(max(trace, 0.0)):>11.2f}")
    rate = result.observations_per_s
    lines.append(f"{result.messages_read} messages read, {result.pairs} pairs, {result.fused} observations fused "
                 f"in {result.wall_s:.3f} s ({rate:.0f} observations/s; fusing alone {result.fuse_s:.3f} s)")
    if result.rejected:
        lines.append(f"rejected: {dict(sorted(result.rejected.items()))}")
    if result.skipped:
        lines.append(f"skipped pairs: {dict(sorted(result.skipped.items()))}")
    diff = result.differences()
    if diff is None:
        lines.append("no recorded landmarks/estimates to compare with")
    else:
        verdict = "reproduced" if result.matches_recorded(tolerance) else "DIFFERENT from"
        lines.append(f"{verdict} the last recorded estimates: max |d mean| {diff['max_mean_diff_m']:.3g} m, "
                     f"max |d cov| {diff['max_cov_diff_m2']:.3g} m^2"
                     + (f", counts differ for {diff['count_mismatch_ids']}" if diff["count_mismatch_ids"] else "")
                     + (f", missing {diff['missing_ids']}" if diff["missing_ids"] else ""))
    for d in result.pair_differences:
        lines.append(f"pair {d['stamp_ns'] // 1_000_000_000}.{d['stamp_ns'] % 1_000_000_000:09d}: replay fused "
                     f"{d['replayed'] or 'nothing'}, the robot {d['recorded'] or 'nothing'}: {d['reason']}")
    for d in result.damage:
        lines.append(f"DAMAGE {d}")
    for w in result.warnings:
        lines.append(f"WARNING {w}")
    return "\n".join(lines)


def main(argv=None):
    """Entry point of ``dhc-replay``; returns the exit status."""
    args = parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="[dhc-replay] %(levelname)s %(message)s")
    from dhc_hardware.errors import HardwareError
    from planner_core.errors import PlannerError

    import pathlib

    from .engine import replay_bag
    from .topics import TopicMap
    bag = args.bag
    if bag is None:
        if not args.run_dir:
            print("dhc-replay: error: give a BAG or --run-dir", file=sys.stderr)
            return 2
        bag = pathlib.Path(args.run_dir) / "bag"
    try:
        tmap = TopicMap.from_options(**{k[len("topic_"):]: v for k, v in vars(args).items()
                                        if k.startswith("topic_")})
        result = replay_bag(bag, robot=args.robot, bundle=args.bundle, params_file=args.params,
                            overrides=_overrides(args.param), rate=args.rate,
                            observations_only=args.observations_only, pose_lookup=args.pose_lookup,
                            namespace=args.namespace, topic_map=tmap, pan_joint=args.pan_joint,
                            run_dir=args.run_dir, camera=args.camera)
    except (HardwareError, PlannerError, ValueError, OSError) as exc:
        print(f"dhc-replay: error: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result.as_dict(), indent=2, default=float))
    else:
        print(format_result(result, args.tolerance))
    for w in result.warnings:
        logger.warning(w)
    ok = not result.damage and (result.recorded is None or result.matches_recorded(args.tolerance))
    if not ok:
        return 1
    return 3 if result.warnings and not args.allow_defaults else 0


if __name__ == "__main__":
    sys.exit(main())
