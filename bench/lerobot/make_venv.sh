#!/usr/bin/env bash
# Make (or reuse) the LeRobot virtualenv the LeRobot checks run in, and print its python.
#   bench/lerobot/make_venv.sh [DIR]     (default: $V2C_LEROBOT_VENV, else ~/.cache/v2c-data/lerobot-venv)
# It cannot share the project's virtualenv (lerobot 0.4.4 pins torch<2.11, av<16,
# opencv-python-headless<4.13). Seen here: 2.6 min, 6 GB (a CUDA build of torch 2.10).
# LeRobot's default video decoder, torchcodec, needs FFmpeg's shared libraries (Debian: ffmpeg);
# without them the check uses LeRobot's pyav backend.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${1:-${V2C_LEROBOT_VENV:-$HOME/.cache/v2c-data/lerobot-venv}}"
stamp="$venv/.v2c-requirements"
if [ -x "$venv/bin/python" ] && cmp -s "$here/requirements.txt" "$stamp"; then
  echo "$venv/bin/python"; exit 0
fi
rm -rf "$venv"
python3 -m venv "$venv" >&2
"$venv/bin/pip" install -q -r "$here/requirements.txt" >&2
cp "$here/requirements.txt" "$stamp"
echo "$venv/bin/python"
