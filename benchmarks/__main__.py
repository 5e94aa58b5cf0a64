"""``python -m benchmarks [chain ...] [--quick]``: run benchmarks and write their tables to docs/benchmarks/."""

from __future__ import annotations

import argparse

from . import calibration, chain, fem, rest_stability, scaling, speed_target, sphere, trimming, work_precision

SUITES = {"chain": chain.main, "fem": fem.main, "sphere": sphere.main, "calibration": calibration.main,
          "scaling": scaling.main, "trimming": trimming.main, "work_precision": work_precision.main,
          "speed_target": speed_target.main, "rest_stability": rest_stability.main}
DEFAULT = ("chain", "fem", "sphere")  # the others take from ten minutes to an hour: run them by name


def main() -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks")
    parser.add_argument("suites", nargs="*", choices=[[], *SUITES], default=[], help=f"default: {' '.join(DEFAULT)}")
    parser.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    parser.add_argument("--scene", action="append", metavar="NAME",
                        help="work_precision only: measure this scene (repeatable); the report keeps the others")
    args = parser.parse_args()
    if args.scene and (args.suites or DEFAULT) != ["work_precision"]:
        parser.error("--scene goes with the work_precision suite alone")
    for name in args.suites or DEFAULT:
        print(f"benchmark {name}:")
        if args.scene:
            SUITES[name](quick=args.quick, scenes=args.scene)
        else:
            SUITES[name](quick=args.quick)


if __name__ == "__main__":
    main()
