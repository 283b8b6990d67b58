#!/usr/bin/env bash
# Peer comparison for exhaustive LPS registration: installs numpy, scipy and OpenCV in a venv under
# target/, then runs benches/peers.py (ours, OpenCV matchTemplate, scipy.signal.correlate on the same
# inputs, single-threaded, with a check that the peers' scores equal ours). Usage: benches/peers.sh [REPEATS]
set -euo pipefail
cd "$(dirname "$0")/.."
venv=target/peers-venv
if [[ ! -x $venv/bin/python ]] || ! $venv/bin/python -c 'import numpy, scipy, cv2' 2>/dev/null; then
  python3 -m venv "$venv"
  "$venv/bin/pip" install --quiet --disable-pip-version-check numpy==2.4.6 scipy==1.17.1 opencv-python-headless==5.1.0.95
fi
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 "$venv/bin/python" benches/peers.py "$work" "${1:-30}"
