#!/usr/bin/env bash
# Make (or reuse) the Label Studio virtualenv of `bench_serve.py --peer label-studio`, and print its python.
#   bench/label_studio/make_venv.sh [DIR]   (default: $V2C_LABEL_STUDIO_VENV, else ~/.cache/v2c-data/label-studio-venv)
# Bench-only: Label Studio's pins (Django and its stack) do not belong in the project's venv.
# Seen here: 1.7 to 8 minutes (warm or cold pip cache) and 1 GB.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
exec "$here/../make_venv.sh" "$here/requirements.txt" "${1:-${V2C_LABEL_STUDIO_VENV:-$HOME/.cache/v2c-data/label-studio-venv}}" bin/label-studio
