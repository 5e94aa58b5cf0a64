#!/usr/bin/env bash
# One entry point for a fresh machine: creates .venv on first use, installs the project, then
#   ./run.sh                compile and run the paper's Case 1 (sphere drop), writing its figures to out/figures/
#   ./run.sh paper          both of the paper's cases, into out/figures/
#   ./run.sh test           run the test suite (what CI runs)
#   ./run.sh bench [NAME]   run the benchmarks, writing out/benchmarks/
#   ./run.sh docs           regenerate the tracked docs/figures/ and docs/benchmarks/ (chain, fem, sphere)
# out/ is git-ignored; only `docs` (or --docs) rewrites tracked files.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
if ! .venv/bin/python -c "import bondgraph, codegen, pytest" 2>/dev/null || [ pyproject.toml -nt .venv/.installed ]; then
  .venv/bin/python -m pip install --quiet --upgrade pip
  .venv/bin/python -m pip install --quiet -e '.[test]'
  touch .venv/.installed
fi
export MPLBACKEND=Agg
case "${1:-demo}" in
  demo)
    # the paper's Case 1: compile models/sphere_drop.py, simulate 3 s, write out/figures/ (Fig. 4, force map)
    shift || true
    .venv/bin/python -m bondgraph.paper --case 1 "$@"
    ;;
  paper)
    # both of the paper's cases (Figs. 4-7 and the contact-force maps)
    shift
    .venv/bin/python -m bondgraph.paper --case both "$@"
    ;;
  test)
    shift
    .venv/bin/python -m pytest -q "$@"
    ;;
  bench)
    shift
    .venv/bin/python -m benchmarks "$@"
    ;;
  docs)
    # the measured numbers and figures the docs show, from this machine: about ten minutes
    .venv/bin/python -m bondgraph.paper --case both --docs
    .venv/bin/python -m benchmarks --docs
    ;;
  *)
    echo "usage: ./run.sh [demo|paper|test|bench|docs]" >&2
    exit 2
    ;;
esac
