#!/usr/bin/env bash
# Set up vsenvs on a fresh Debian/Ubuntu machine: software OpenGL for headless MuJoCo
# rendering, and a virtual environment .venv with the package, every extra and the test tools,
# at the exact versions of constraints.txt (refreshed by tools/lock.sh).
set -euo pipefail
cd "$(dirname "$0")"

egl_pkgs="libegl1 libegl-mesa0 libgl1-mesa-dri libopengl0"
if command -v dpkg >/dev/null && ! dpkg -s $egl_pkgs >/dev/null 2>&1; then
  sudo=""; [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq $egl_pkgs
fi

[ -x .venv/bin/python ] || python3 -m venv .venv
pip=(.venv/bin/python -m pip install -q -c constraints.txt)
"${pip[@]}" --upgrade pip
# torch from PyTorch's CPU index first: PyPI's Linux torch is the CUDA build (3.2 GB of nvidia-*
# wheels and Triton). Its 2.13.0+cpu satisfies the pin torch==2.13.0, so the next step keeps it
# and takes torch's own requirements from PyPI.
"${pip[@]}" --no-deps --index-url https://download.pytorch.org/whl/cpu torch
"${pip[@]}" -e ".[test]"
