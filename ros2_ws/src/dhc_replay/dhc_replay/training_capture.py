"""``dhc-training-from-bag``: an Appendix A training set from a recorded bag.

On a real robot the bias fit (``dhc-fit-bias --input``) needs image pairs of balls whose
centres are known (surveyed, or OptiTrack markers on the balls). Record a bag while the
robot looks at the balls from many ranges and angles (``record: true``, or the recorder
by hand), write the ball centres into a truth file, and this command detects every ball
of every usable pair exactly as ``triangulation_kf`` would see it (same parameters,
rectification, stamped pose / pan lookup and stillness check as ``dhc-replay``) and pairs
each raw detection with its ground-truth projection through the rig pose: a training set
(``dhc_hardware.vision.training.TrainingSet``, NPZ) for ``dhc-fit-bias --input``.

Truth files: the fake world's ``world_truth.json`` (``{"landmarks": [{"color": ..,
"position": [x, y, z]}, ..]}``), or YAML / JSON ``{"balls": [{"color": red, "position":
[x, y, z]}, ..]}`` (m, map frame).
"""
import argparse
import collections
import dataclasses
import json
import logging
import pathlib
import sys

import numpy as np
import yaml
from dhc_hardware.errors import HardwareConfigError

from .bag_reader import BagFormatError, BagReader
from .engine import _Decoder, _Pacer, ReplayResult, image_pairs
from .topics import collect, select_robot
from .estimator_setup import LandmarkPriors, build_estimator, resolve_params

logger = logging.getLogger(__name__)


def load_truth(path):
    """Ball centres by colour from a truth file (see the module docstring).

    Returns
    -------
    dict
        ``{color: ndarray (3,)}``, m.

    Raises
    ------
    HardwareConfigError
        Unreadable file, unknown layout, missing or non-finite position, duplicate colour.
    """
    path = pathlib.Path(path)
    try:
        text = path.read_text()
        doc = json.loads(text) if path.suffix == ".json" else yaml.safe_load(text)
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise HardwareConfigError(f"truth: cannot read {path}: {exc}") from None
    rows = doc.get("landmarks", doc.get("balls")) if isinstance(doc, dict) else None
    if not isinstance(rows, list) or not rows:
        raise HardwareConfigError(f"truth: {path} needs a non-empty 'balls' (or 'landmarks') list")
    truth = {}
    for i, row in enumerate(rows):
        where = f"truth.balls[{i}]"
        if not isinstance(row, dict) or not isinstance(row.get("color"), str):
            raise HardwareConfigError(f"{where}.color: missing")
        try:
            pos = np.asarray(row.get("position"), dtype=float)
        except (TypeError, ValueError):
            pos = np.full(0, np.nan)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise HardwareConfigError(f"{where}.position: must be [x, y, z] (finite, m)")
        if row["color"] in truth:
            raise HardwareConfigError(f"{where}.color: duplicate colour {row['color']!r}")
        truth[row["color"]] = pos
    return truth


@dataclasses.dataclass
class CaptureResult:
    """Outcome of :func:`training_set_from_bag`."""

    robot: str
    params_source: str
    training_set: object = None           # TrainingSet, or None if no sample
    pairs: int = 0
    samples_per_color: dict = dataclasses.field(default_factory=dict)
    skipped: dict = dataclasses.field(default_factory=dict)
    dropped: dict = dataclasses.field(default_factory=dict)
    damage: list = dataclasses.field(default_factory=list)


def training_set_from_bag(bag, truth, robot=None, params_file=None, overrides=None, max_range_m=None):
    """Detect the balls of every usable pair of ``robot`` and pair them with the truth.

    Parameters
    ----------
    bag : path-like
    truth : dict
        ``{color: (3,) position}`` (:func:`load_truth`), m.
    robot : str, optional
        Default: the only robot with images in the bag.
    params_file, overrides
        ``triangulation_kf`` parameters, as for ``dhc-replay``.
    max_range_m : float, optional
        Drop detections whose true centre is farther from the rig (default: the
        parameters' ``max_range_m``).

    Returns
    -------
    CaptureResult

    Raises
    ------
    BagFormatError, HardwareConfigError
    """
    from dhc_hardware.vision.training import TrainingSet
    reader = BagReader(bag)
    sel = select_robot(collect(reader), robot)
    robot, kinds = sel.robot, sel.kinds
    if not (kinds.get("left") and kinds.get("right")):
        raise HardwareConfigError(f"robot {robot}: no image pairs in the bag")
    params, source = resolve_params(bag, robot, params_file, overrides)
    colors = sorted(truth)
    priors = LandmarkPriors(np.arange(len(colors)), colors, np.array([truth[c] for c in colors]),
                            np.broadcast_to(np.eye(3), (len(colors), 3, 3)).copy(), "truth file")
    setup = build_estimator(params, priors)
    limit = float(params["max_range_m"] if max_range_m is None else max_range_m)
    detector, camera = setup.estimator.pipeline.detector, setup.camera
    res = CaptureResult(robot, source)
    decode = _Decoder(reader, ReplayResult(str(bag), robot, "images", "", "", {}, None))
    skipped, dropped = collections.Counter(), collections.Counter()
    raw, points, rotations, translations, names = [], [], [], [], []
    for _, left, right, pose, pan in image_pairs(setup, kinds, decode, skipped, _Pacer("max", None)):
        res.pairs += 1
        rig = setup.estimator.rig_pose(pose, pan)
        for det in detector.detect(left, right).detections:
            if det.color not in truth:
                dropped["no_truth"] += 1
                continue
            p_rig = rig.rotation.T @ (truth[det.color] - rig.translation)
            if p_rig[2] <= 0 or np.linalg.norm(p_rig) > limit:
                dropped["out_of_range"] += 1
                continue
            raw.append(det.pixels)
            points.append(truth[det.color])
            rotations.append(rig.rotation)
            translations.append(rig.translation)
            names.append(det.color)
    if raw:
        res.training_set = TrainingSet.from_ground_truth(np.array(raw), np.array(points), np.array(rotations),
                                                         np.array(translations), camera.focal_px,
                                                         camera.baseline, names)
    res.samples_per_color = dict(collections.Counter(names))
    res.skipped, res.dropped, res.damage = dict(skipped), dict(dropped), list(reader.damage)
    return res


def build_parser():
    p = argparse.ArgumentParser(prog="dhc-training-from-bag", description=__doc__.splitlines()[0])
    p.add_argument("bag", help="bag directory or .mcap file")
    p.add_argument("--truth", required=True, help="ball centres: world_truth.json or a YAML/JSON 'balls' list")
    p.add_argument("-o", "--output", required=True, help="training set to write (.npz)")
    p.add_argument("--robot", default=None, help="robot namespace (default: the only one with images)")
    p.add_argument("--params-file", default=None, help="triangulation_kf parameters (default: the run's)")
    p.add_argument("--max-range", type=float, default=None, help="drop balls farther than this from the rig, m")
    return p


def main(argv=None):
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    args = build_parser().parse_args(argv)
    try:
        res = training_set_from_bag(args.bag, load_truth(args.truth), args.robot, args.params_file,
                                    max_range_m=args.max_range)
    except (BagFormatError, HardwareConfigError) as exc:
        print(f"dhc-training-from-bag: {exc}", file=sys.stderr)
        return 2
    for d in res.damage:
        print(f"damage: {d}", file=sys.stderr)
    print(f"robot {res.robot}: {res.pairs} usable pairs, skipped {res.skipped or 'none'}, "
          f"detections dropped {res.dropped or 'none'} (parameters: {res.params_source})")
    if res.training_set is None:
        print("dhc-training-from-bag: no ball of the truth file was detected; nothing written", file=sys.stderr)
        return 1
    out = pathlib.Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    res.training_set.save(out)
    err = res.training_set.raw_pixels - res.training_set.true_pixels
    print(f"{len(res.training_set)} samples {res.samples_per_color} -> {out}; raw - true pixels: "
          f"mean {np.round(err.mean(axis=0), 3).tolist()} px, rms {np.round(np.sqrt((err ** 2).mean(axis=0)), 3).tolist()} px")
    print(f"next: dhc-fit-bias --input {out} --output BIAS.yaml")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
