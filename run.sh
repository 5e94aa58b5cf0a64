#!/usr/bin/env bash
# One entry point for a fresh machine: creates .venv on first use, installs the project, then
#   ./run.sh          compile and run the paper's Case 1 (sphere drop), writing its figures to docs/figures/
#   ./run.sh paper    both of the paper's cases
#   ./run.sh test     run the test suite (what CI runs)
#   ./run.sh bench    run the benchmarks, writing docs/benchmarks/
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
    # the paper's Case 1: compile models/sphere_drop.py, simulate 3 s, write docs/figures/ (Fig. 4, force map)
    .venv/bin/python -m bondgraph.paper --case 1
    ;;
  paper)
    # both of the paper's cases (Figs. 4-7 and the contact-force maps)
    .venv/bin/python -m bondgraph.paper --case both
    ;;
  test)
    shift
    .venv/bin/python -m pytest -q "$@"
    ;;
  bench)
    shift
    .venv/bin/python -m benchmarks "$@"
    ;;
  *)
    echo "usage: ./run.sh [demo|paper|test|bench]" >&2
    exit 2
    ;;
esac
