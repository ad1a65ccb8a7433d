#!/usr/bin/env bash
# The kit's two entry points; each sets up what it needs first.
#   bash run.sh reproduce   -- set up, then run every notebook headless (quick profile) into results/
#   bash run.sh test        -- set up, then run the whole test suite (unit tests + every notebook)
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null 2>&1 || PY=python3
"$PY" -c 'import sys; assert sys.version_info[:2] == (3, 11), "fprepro needs Python 3.11, found " + sys.version.split()[0]'
if [ ! -x .venv/bin/python ]; then "$PY" -m venv .venv; fi
stamp=.venv/.fprepro-installed
log=.venv/install.log
want=$(cat requirements.txt pyproject.toml | sha256sum | cut -c1-16)
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setting up .venv (pinned requirements; a few minutes the first time; log: $log)"
  if ! { .venv/bin/python -m pip install -q --upgrade pip &&
         .venv/bin/python -m pip install -q -r requirements.txt &&
         .venv/bin/python -m pip install -q --no-deps -e .; } >"$log" 2>&1; then
    tail -n 40 "$log" >&2
    echo "error: setting up .venv failed; the whole log is $log" >&2
    exit 1
  fi
  echo "$want" > "$stamp"
  echo ".venv ready"
fi
export MPLBACKEND=Agg
case "${1:-}" in
  reproduce) shift; exec .venv/bin/python -m fprepro reproduce --profile quick "$@" ;;
  test) shift; export FPREPRO_PROFILE=quick OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 FPREPRO_WORKERS=1
        # two test processes, one BLAS thread and no LocalCluster each (they fill the cores); the longest tests
        # first (tests/conftest.py), handed out one at a time to whichever process is free
        exec .venv/bin/python -m pytest -q -n 2 --dist load --maxschedchunk 1 tests "$@" ;;
  *) echo "usage: bash run.sh reproduce|test" >&2; exit 2 ;;
esac
