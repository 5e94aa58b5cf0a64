"""``python -m benchmarks [chain ...] [--quick] [--docs | --out DIR]``: run benchmarks and write their reports.

Reports go to out/benchmarks/ (git-ignored) unless --docs asks for the tracked docs/benchmarks/.
"""

from __future__ import annotations

import argparse

from . import calibration, chain, common, contact_switches, fem, fmu, rest_stability, scaling, speed_target, sphere, trimming, work_precision

SUITES = {"chain": chain.main, "fem": fem.main, "sphere": sphere.main, "calibration": calibration.main,
          "scaling": scaling.main, "trimming": trimming.main, "work_precision": work_precision.main,
          "speed_target": speed_target.main, "rest_stability": rest_stability.main, "fmu": fmu.main,
          "contact_switches": contact_switches.main}
DEFAULT = ("chain", "fem", "sphere")  # the others take from ten minutes to an hour: run them by name


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m benchmarks")
    parser.add_argument("suites", nargs="*", choices=[[], *SUITES], default=[], help=f"default: {' '.join(DEFAULT)}")
    parser.add_argument("--quick", action="store_true", help="smaller sizes, for a smoke run")
    parser.add_argument("--scene", action="append", metavar="NAME",
                        help="work_precision only: measure this scene (repeatable); the report keeps the others")
    parser.add_argument("--kernel", choices=["python", "c"], action="append",
                        help="work_precision only: measure on this rhs (repeatable; default both); the report "
                             "keeps the others")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--docs", action="store_true", help="rewrite the tracked reports in docs/benchmarks/")
    where.add_argument("--out", metavar="DIR", help="write the reports into DIR (default: out/benchmarks/)")
    args = parser.parse_args(argv)
    for flag, given in (("--scene", args.scene), ("--kernel", args.kernel)):
        if given and (args.suites or DEFAULT) != ["work_precision"]:
            parser.error(f"{flag} goes with the work_precision suite alone")
    if args.docs and args.quick:
        parser.error("--docs keeps measured reports: it does not go with --quick")
    common.set_out_dir(common.DOCS if args.docs else args.out or common.DEFAULT_OUT)
    for name in args.suites or DEFAULT:
        print(f"benchmark {name}:")
        if args.scene or args.kernel:
            SUITES[name](quick=args.quick, scenes=args.scene, kernels=tuple(args.kernel or ("python", "c")))
        else:
            SUITES[name](quick=args.quick)


if __name__ == "__main__":
    main()
