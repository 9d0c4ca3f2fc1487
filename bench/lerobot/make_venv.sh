#!/usr/bin/env bash
# Make (or reuse) the LeRobot virtualenv the LeRobot checks run in, and print its python.
#   bench/lerobot/make_venv.sh [DIR]     (default: $V2C_LEROBOT_VENV, else ~/.cache/v2c-data/lerobot-venv)
# It cannot share the project's virtualenv (lerobot 0.4.4 pins torch<2.11, av<16,
# opencv-python-headless<4.13). Seen here: 2.6 min, 6 GB (a CUDA build of torch 2.10).
# LeRobot's default video decoder, torchcodec, needs FFmpeg's shared libraries (Debian: ffmpeg);
# without them the check uses LeRobot's pyav backend.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
exec "$here/../make_venv.sh" "$here/requirements.txt" "${1:-${V2C_LEROBOT_VENV:-$HOME/.cache/v2c-data/lerobot-venv}}" bin/python
