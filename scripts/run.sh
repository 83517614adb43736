#!/usr/bin/env bash
# Sets up (idempotently) a virtual environment with everything from PyPI, then
#   scripts/run.sh main [DIR]   runs the main job (pgnn-ffw demo, results in DIR, default results/)
#   scripts/run.sh test [ARGS]  runs the whole test suite (pytest ARGS)
#   scripts/run.sh bench [ARGS] runs every benchmark (benchmarks/run_all ARGS; --smoke: smallest sizes)
# The pins live in requirements/constraints.txt: torch 2.13.0 is the CPU wheel
# on this machine's disk (any other version pulls a CUDA build of several GB).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV="${PGNN_VENV:-.venv}"
PY="${PYTHON:-python3}"
if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
stamp="$VENV/.pgnn-installed"
want="$(cat setup.py requirements/*.txt | sha256sum | cut -c1-16)"
if [ "$(cat "$stamp" 2>/dev/null || true)" != "$want" ]; then
  echo "installing into $VENV (log: $VENV/pip-install.log) ..." >&2
  # pip compiles each installed module to bytecode in one process (torch's alone: about a minute on 2
  # cores); compileall does the same on every core, afterwards. Files that do not compile (none needed
  # here) are skipped by both alike. The packages' own test suites (2,004 files, 35 of 160 MB of source,
  # none imported by any process of this package's suite) are left out: 26 s instead of 31 s.
  if ! "$VENV/bin/pip" install --disable-pip-version-check --no-compile \
      -c requirements/constraints.txt \
      -r requirements/ros-pypi.txt -r requirements/test.txt -e . > "$VENV/pip-install.log" 2>&1; then
    grep -v "^WARNING: Location" "$VENV/pip-install.log" | tail -40 >&2
    exit 1
  fi
  "$VENV/bin/python" -m compileall -q -j 0 -x 'site-packages/(.+/)?tests?/' "$VENV/lib" >> "$VENV/pip-install.log" 2>&1 || true
  echo "$want" > "$stamp"
fi
export PATH="$PWD/$VENV/bin:$PATH"
cmd="${1:-test}"; shift || true
case "$cmd" in
  main) exec "$VENV/bin/pgnn-ffw" demo --out "${1:-results}" ;;
  reproduce) exec "$VENV/bin/pgnn-ffw" reproduce --out "${1:-results/reproduce}" ;;
  test) exec "$VENV/bin/python" -m pytest "$@" ;;
  bench) exec "$VENV/bin/python" benchmarks/run_all "$@" ;;
  *) echo "usage: scripts/run.sh main [DIR] | reproduce [DIR] | test [PYTEST ARGS] | bench [--smoke]" >&2; exit 2 ;;
esac
