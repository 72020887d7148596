#!/usr/bin/env bash
# Stereo benchmark on every Middlebury pair of the dataset folder (2003, 2005, 2006, 2014):
# OpenCV StereoSGBM (all four modes, and SGBM followed by the WLS filter) as the baseline, then
# iolite's `eval-stereo`, same pairs, disparity ranges and metric definitions, same machine,
# same run.
#
#   scripts/bench-stereo.sh [stereo_opencv.py options, e.g. --threads 2 --repeat 7 --save-dir DIR]
#
# Environment:
#   DATASET   folder of pair folders (default ../shared/data/stereo/middlebury, relative to
#             the repo root)
#   NO_BUILD  set to 1 to skip `cargo build --release -p iolite` and use target/release/iolite as is
#
# The combined output is printed and written to scripts/bench/runs/<date>-stereo.txt
# (-2, -3, ... appended when that file exists). A run whose iolite step fails is not
# written there: the log is left in a temporary file and the script exits 1.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$repo"

OPENCV_PIN="opencv-contrib-python-headless==4.12.0.88"
NUMPY_PIN="numpy==2.2.6"

die() { echo "bench-stereo.sh: error: $*" >&2; exit 1; }
git_state() {
    local rev
    rev="$(git rev-parse --short HEAD 2>/dev/null)" || { echo unknown; return; }
    if git diff --quiet HEAD 2>/dev/null; then echo "$rev"; else echo "$rev (uncommitted changes)"; fi
}

# --- dataset -----------------------------------------------------------------
DATASET="${DATASET:-../shared/data/stereo/middlebury}"
[[ -d "$DATASET" ]] || die "dataset folder '$DATASET' not found (relative to $repo); set DATASET"
DATASET="$(cd "$DATASET" && pwd)"
ls "$DATASET"/*/ >/dev/null 2>&1 || die "dataset folder '$DATASET' holds no pair folders"

# --- Python environment ------------------------------------------------------
venv="$repo/.venv-bench"   # its own: the pins differ from scripts/python/requirements.txt
py="$venv/bin/python"
if [[ ! -x "$py" ]]; then
    echo "bench-stereo.sh: creating $venv" >&2
    python3 -m venv "$venv" || die "cannot create a virtual environment at $venv (python3 -m venv)"
fi
want_cv="${OPENCV_PIN#*==}"; want_cv="${want_cv%.*}"   # 4.12.0.88 -> cv2.__version__ 4.12.0
want_np="${NUMPY_PIN#*==}"
have="$("$py" -c 'import cv2, numpy; cv2.ximgproc; print(cv2.__version__, numpy.__version__)' 2>/dev/null || true)"
if [[ "$have" != "$want_cv $want_np" ]]; then
    echo "bench-stereo.sh: installing $OPENCV_PIN $NUMPY_PIN into $venv" >&2
    "$py" -m pip install --quiet --disable-pip-version-check "$OPENCV_PIN" "$NUMPY_PIN" \
        || die "pip install $OPENCV_PIN $NUMPY_PIN failed (is PyPI reachable?)"
fi

# --- run ---------------------------------------------------------------------
log="$(mktemp "${TMPDIR:-/tmp}/bench-stereo.XXXXXX")"
cpu="$(sed -n 's/^model name[[:space:]]*: //p' /proc/cpuinfo 2>/dev/null | head -n1 || true)"
{
    echo "# stereo benchmark — $(date +%F), $(nproc) cores, ${cpu:-unknown CPU}"
    echo "# command: scripts/bench-stereo.sh $*"
    echo "# dataset: $DATASET (every pair folder; layouts, ground-truth scales and disparity ranges as stereo_opencv.py and eval-stereo print them)"
    echo "# git: $(git_state)"
    echo
    echo "## OpenCV StereoSGBM"
} | tee "$log"

"$py" "$repo/scripts/bench/stereo_opencv.py" --dataset "$DATASET" "$@" | tee -a "$log"

{
    echo
    echo "## iolite eval-stereo"
    echo "# command: target/release/iolite eval-stereo --dataset $DATASET"
} | tee -a "$log"

iolite_rc=0
if [[ "${NO_BUILD:-0}" != 1 ]]; then
    echo "bench-stereo.sh: cargo build --release -p iolite" >&2
    cargo build --release -p iolite || iolite_rc=$?
    if [[ $iolite_rc -ne 0 ]]; then
        echo "# FAILED: cargo build --release -p iolite exited $iolite_rc" | tee -a "$log"
    fi
fi
if [[ $iolite_rc -eq 0 ]]; then
    if [[ ! -x target/release/iolite ]]; then
        echo "# FAILED: target/release/iolite does not exist" | tee -a "$log"
        iolite_rc=1
    else
        target/release/iolite eval-stereo --dataset "$DATASET" 2>&1 \
            | tee -a "$log" || iolite_rc=$?
        if [[ $iolite_rc -ne 0 ]]; then
            echo "# FAILED: iolite eval-stereo exited $iolite_rc" | tee -a "$log"
        fi
    fi
fi

if [[ $iolite_rc -ne 0 ]]; then
    echo "bench-stereo.sh: the iolite step failed; nothing written to scripts/bench/runs/." >&2
    echo "bench-stereo.sh: the output so far is in $log" >&2
    exit 1
fi

# --- keep the run ------------------------------------------------------------
runs="$repo/scripts/bench/runs"
mkdir -p "$runs"
base="$runs/$(date +%F)-stereo"
out="$base.txt"
n=2
while [[ -e "$out" ]]; do
    out="$base-$n.txt"
    n=$((n + 1))
done
cp "$log" "$out"
rm -f "$log"
echo "bench-stereo.sh: written to ${out#"$repo"/}" >&2
