#!/usr/bin/env bash
# Side-by-side speed and accuracy against OpenCV (a tool, not part of CI).
# Installs opencv-python-headless into a throwaway venv, builds weldstereo in release mode and
# prints both on ../shared/data/stereo with time ratios (weldstereo / OpenCV; below 1 = faster).
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
data=${DATA:-$root/../shared/data/stereo}
[ -d "$data" ] || { echo "compare_opencv: no stereo data at $data" >&2; exit 2; }
venv=$(mktemp -d)
trap 'rm -rf "$venv"' EXIT
python3 -m venv "$venv"
"$venv/bin/pip" install -q opencv-python-headless numpy
(cd "$root" && cargo build --release -q -p weldstereo-host)
"$venv/bin/python" "$root/benches/compare_opencv.py" --exe "$root/target/release/weldstereo" --data "$data" "$@"
