"""Benchmark suite runner (``make bench``).

Discovers ``bench/bench_*.py`` modules; every module-level function named
``bench_<name>`` is one benchmark. A benchmark returns a dict with

``measured``   dict of measured values (numbers, with units in the key names),
``baseline``   dict of the baseline measured in the same run (or ``None``),
``ratio``      float, baseline / measured for speed (>1 means we are faster) or the
               quality ratio the issue names; its meaning is given in ``ratio_meaning``,
``target``     str, the issue's target in words,
``met``        bool, whether the target is met.

Results are written to ``bench/results.json`` (one key per benchmark) and printed
as a table. ``--only SUBSTRING`` runs a subset and merges it into the existing file.
"""
import argparse
import importlib.util
import json
import logging
import pathlib
import platform
import sys
import time
import traceback

HERE = pathlib.Path(__file__).resolve().parent


def discover():
    """Yield (name, function) for every benchmark in bench/bench_*.py, in file order."""
    for path in sorted(HERE.glob("bench_*.py")):
        spec = importlib.util.spec_from_file_location(path.stem, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
        for attr, fn in list(vars(module).items()):   # a warning adds __warningregistry__
            if attr.startswith("bench_") and callable(fn):
                yield attr[len("bench_"):], fn


def _fmt(value):
    if isinstance(value, float):
        return f"{value:.4g}"
    if isinstance(value, dict):
        return ", ".join(f"{k}={_fmt(v)}" for k, v in value.items())
    return str(value)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE / "results.json"))
    parser.add_argument("--only", action="append", default=[],
                        help="run only benchmarks whose name contains this (repeatable)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    out = pathlib.Path(args.out)
    results = {}
    if args.only and out.exists():
        results = json.loads(out.read_text()).get("benchmarks", {})
    failures = 0
    for name, fn in discover():
        if args.only and not any(s in name for s in args.only):
            continue
        print(f"running {name} ...", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        try:
            res = fn()
        except Exception:  # a broken benchmark is reported, the suite goes on
            failures += 1
            res = {"error": traceback.format_exc(limit=5)}
        res["wall_seconds"] = time.perf_counter() - t0
        results[name] = res
    doc = {
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "cpus": __import__("os").cpu_count()},
        "benchmarks": results,
    }
    out.write_text(json.dumps(doc, indent=2, sort_keys=True) + "\n")
    print(f"\n{'benchmark':34} {'met':5} {'ratio':>9}  measured  |  baseline  |  target")
    print("-" * 110)
    for name, res in results.items():
        if "error" in res:
            print(f"{name:34} ERROR  {res['error'].splitlines()[-1]}")
            continue
        ratio = res.get("ratio")
        print(f"{name:34} {str(res.get('met', '-')):5} {_fmt(ratio) if ratio is not None else '-':>9}  "
              f"{_fmt(res.get('measured'))}  |  {_fmt(res.get('baseline'))}  |  {res.get('target', '')}")
    print(f"\nwrote {out}")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
