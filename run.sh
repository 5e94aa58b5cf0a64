#!/usr/bin/env bash
# One entry point for a fresh machine: creates .venv on first use, installs the project, then
#   ./run.sh          compile and run the demo scene, writing results/ (plot and data)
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
    mkdir -p results
    .venv/bin/bondgraph compile models/quarter_car.py
    .venv/bin/bondgraph run generated/quarter_car.py --out results/quarter_car.npz --plot results/quarter_car.png
    .venv/bin/bondgraph compile models/chain.py
    .venv/bin/bondgraph run generated/chain.py --out results/chain.npz --plot results/chain.png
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
    echo "usage: ./run.sh [demo|test|bench]" >&2
    exit 2
    ;;
esac
