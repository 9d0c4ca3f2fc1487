#!/usr/bin/env bash
# Make (or reuse) the Label Studio virtualenv of `bench_serve.py --peer label-studio`, and print its python.
#   bench/label_studio/make_venv.sh [DIR]   (default: $V2C_LABEL_STUDIO_VENV, else ~/.cache/v2c-data/label-studio-venv)
# Bench-only: Label Studio's pins (Django and its stack) do not belong in the project's venv.
# Seen here: 1.7 to 8 minutes (warm or cold pip cache) and 1 GB.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${1:-${V2C_LABEL_STUDIO_VENV:-$HOME/.cache/v2c-data/label-studio-venv}}"
stamp="$venv/.v2c-requirements"
if [ -x "$venv/bin/label-studio" ] && cmp -s "$here/requirements.txt" "$stamp"; then
  echo "$venv/bin/python"; exit 0
fi
rm -rf "$venv"
python3 -m venv "$venv" >&2
"$venv/bin/pip" install -q -r "$here/requirements.txt" >&2
cp "$here/requirements.txt" "$stamp"
echo "$venv/bin/python"
