#!/usr/bin/env bash
# Run the default test tier (excludes slow and validate). Extra args go to pytest,
# e.g. `scripts/test.sh -m slow` for the long tier.
set -uo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh || exit 1
.venv/bin/python -m pytest -ra "$@"
rc=$?
if [ "$rc" = 5 ]; then echo "no tests collected" >&2; exit 1; fi
exit "$rc"
