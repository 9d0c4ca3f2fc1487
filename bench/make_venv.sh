#!/usr/bin/env bash
# Make (or reuse) a bench-only virtualenv from a requirements file, and print its python.
#   bench/make_venv.sh REQUIREMENTS DIR [TOOL]
# Reused while DIR/TOOL (default bin/python) runs and the requirements are the ones it was made
# from (a stamp in DIR); made again from scratch otherwise. Called by bench/lerobot/make_venv.sh
# and bench/label_studio/make_venv.sh.
set -euo pipefail
req="$1"
venv="$2"
tool="${3:-bin/python}"
stamp="$venv/.v2c-requirements"
if [ -x "$venv/$tool" ] && cmp -s "$req" "$stamp"; then
  echo "$venv/bin/python"; exit 0
fi
rm -rf "$venv"
python3 -m venv "$venv" >&2
"$venv/bin/pip" install -q -r "$req" >&2
cp "$req" "$stamp"
echo "$venv/bin/python"
