#!/usr/bin/env bash
# Set up everything xval needs on a fresh Debian machine (idempotent):
#   - Debian packages: liggghts (LIGGGHTS-PUBLIC 3.8.0), chromium and chromium-driver (the
#     report's browser test, headless), without their recommends
#   - a project venv .venv with the pinned Python packages of requirements.txt
#     (numpy, numba, h5py, scipy, matplotlib, pytest, MDAnalysis, PyPI lammps + mpich,
#     odrpack, selenium, dask + distributed, jsonschema)
#   - xval itself, editable
set -euo pipefail
cd "$(dirname "$0")/.."

debs=""
command -v liggghts >/dev/null 2>&1 || debs="$debs liggghts"
command -v chromium >/dev/null 2>&1 || debs="$debs chromium"
command -v chromedriver >/dev/null 2>&1 || debs="$debs chromium-driver"
if [ -n "$debs" ]; then
  if [ "$(id -u)" = 0 ]; then SUDO=""; else SUDO="sudo"; fi
  echo "setup: installing Debian packages:$debs" >&2
  $SUDO apt-get update -qq
  # shellcheck disable=SC2086
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends $debs >/dev/null
fi

PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "setup: creating .venv" >&2
  "$PY" -m venv .venv
fi
stamp=.venv/.xval-installed
want="$(cat requirements.txt pyproject.toml | sha256sum | cut -c1-16)"
if [ ! -f "$stamp" ] || [ "$(cat "$stamp")" != "$want" ]; then
  echo "setup: installing Python packages (pinned, requirements.txt)" >&2
  .venv/bin/python -m pip install -q --upgrade pip
  .venv/bin/python -m pip install -q -r requirements.txt
  .venv/bin/python -m pip install -q --no-deps -e .
  echo "$want" > "$stamp"
fi
