#!/usr/bin/env python3
"""OpenCV StereoSGBM baseline on the Middlebury 2003 quarter-size pairs (Teddy, Cones).

Runs every StereoSGBM mode with the usual OpenCV sample settings and prints, per
(pair, mode), bad-1 / bad-2 / invalid percentages, the median compute() time and the
throughput in million disparity evaluations per second.  The metric definitions are
the ones iolite's `eval-stereo` uses; they are printed in the header.

Usage: stereo_opencv.py [--dataset DIR] [--threads N] [--repeat N] [--save-dir DIR]
"""

import argparse
import os
import platform
import statistics
import sys
import time

import cv2
import numpy as np

PAIRS = ["teddy", "cones"]
MODES = [
    ("SGBM", cv2.StereoSGBM_MODE_SGBM),
    ("HH", cv2.StereoSGBM_MODE_HH),
    ("SGBM_3WAY", cv2.StereoSGBM_MODE_SGBM_3WAY),
    ("HH4", cv2.StereoSGBM_MODE_HH4),
]

MIN_DISP = 0
NUM_DISP = 64
BLOCK = 5
CHANNELS = 3
PARAMS = dict(
    minDisparity=MIN_DISP,
    numDisparities=NUM_DISP,
    blockSize=BLOCK,
    P1=8 * CHANNELS * BLOCK * BLOCK,
    P2=32 * CHANNELS * BLOCK * BLOCK,
    disp12MaxDiff=1,
    uniquenessRatio=10,
    speckleWindowSize=100,
    speckleRange=2,
    preFilterCap=63,
)


def die(msg):
    print(f"stereo_opencv.py: error: {msg}", file=sys.stderr)
    sys.exit(1)


def load_pair(dataset, name):
    folder = os.path.join(dataset, name)
    paths = {k: os.path.join(folder, f) for k, f in
             (("left", "im2.png"), ("right", "im6.png"), ("gt", "disp2.png"))}
    for p in paths.values():
        if not os.path.isfile(p):
            die(f"missing dataset file {p}")
    left = cv2.imread(paths["left"], cv2.IMREAD_COLOR)
    right = cv2.imread(paths["right"], cv2.IMREAD_COLOR)
    gt_raw = cv2.imread(paths["gt"], cv2.IMREAD_UNCHANGED)
    for k, img in (("left", left), ("right", right), ("gt", gt_raw)):
        if img is None:
            die(f"cannot decode {paths[k]}")
    if gt_raw.ndim == 3:  # a ground truth saved as RGB: all channels equal
        gt_raw = gt_raw[:, :, 0]
    if left.shape != right.shape or left.shape[:2] != gt_raw.shape:
        die(f"{name}: size mismatch left {left.shape} right {right.shape} gt {gt_raw.shape}")
    gt = gt_raw.astype(np.float64) / 4.0
    return left, right, gt


def metrics(d, gt):
    """d: float disparity (pixels), gt: float ground truth (0 = unknown)."""
    evaluated = gt > 0
    n = int(evaluated.sum())
    if n == 0:
        die("ground truth has no known pixel")
    de = d[evaluated].astype(np.float64)
    ge = gt[evaluated]
    missing = de < MIN_DISP
    err = np.abs(de - ge)
    bad1 = np.count_nonzero(missing | (err > 1.0)) / n
    bad2 = np.count_nonzero(missing | (err > 2.0)) / n
    invalid = np.count_nonzero(missing) / n
    return bad1, bad2, invalid, n


def write_pfm(path, d):
    """PFM grey float32: 'Pf\\n<w> <h>\\n-1.0\\n', little-endian rows bottom-to-top.
    Missing pixels (d < minDisparity) are written as +inf."""
    out = d.astype(np.float32).copy()
    out[out < MIN_DISP] = np.inf
    h, w = out.shape
    with open(path, "wb") as f:
        f.write(f"Pf\n{w} {h}\n-1.0\n".encode("ascii"))
        f.write(np.ascontiguousarray(out[::-1]).astype("<f4").tobytes())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default=None,
                    help="folder with teddy/ and cones/ (default: $DATASET or "
                         "../shared/data/stereo/middlebury relative to the repo root)")
    ap.add_argument("--threads", type=int, default=2, help="cv2.setNumThreads (default 2)")
    ap.add_argument("--repeat", type=int, default=7,
                    help="timed compute() runs after one warm-up; the median is reported (default 7)")
    ap.add_argument("--save-dir", default=None, help="write each disparity as <pair>-<mode>.pfm here")
    args = ap.parse_args()
    if args.repeat < 1:
        die("--repeat must be >= 1")

    dataset = args.dataset or os.environ.get("DATASET")
    if not dataset:
        repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
        dataset = os.path.join(repo, "..", "shared", "data", "stereo", "middlebury")
    dataset = os.path.normpath(dataset)
    if not os.path.isdir(dataset):
        die(f"dataset folder {dataset} not found (set DATASET or --dataset)")
    if args.save_dir:
        os.makedirs(args.save_dir, exist_ok=True)

    data = {pair: load_pair(dataset, pair) for pair in PAIRS}  # fails before any output
    cv2.setNumThreads(args.threads)

    print(f"# OpenCV StereoSGBM baseline: OpenCV {cv2.__version__}, numpy {np.__version__}, "
          f"Python {platform.python_version()}, cv2 threads {cv2.getNumThreads()} "
          f"(--threads {args.threads}), {os.cpu_count()} CPUs")
    print(f"# dataset: {dataset}")
    print("# params: " + ", ".join(f"{k}={v}" for k, v in PARAMS.items())
          + f"  (P1 = 8*{CHANNELS}*{BLOCK}*{BLOCK}, P2 = 32*{CHANNELS}*{BLOCK}*{BLOCK};"
          " input: 3-channel BGR as loaded by cv2.imread)")
    print("# metrics: gt = disp2.png / 4.0; evaluated = pixels with gt > 0;"
          " d = compute() / 16.0; missing = d < minDisparity;")
    print("#          bad1 = (missing or |d - gt| > 1.0) / evaluated;"
          " bad2 = (missing or |d - gt| > 2.0) / evaluated; invalid = missing / evaluated")
    print(f"# time: median of {args.repeat} compute() calls after one warm-up;"
          " Mde/s = width*height*numDisparities / median_s / 1e6")

    rows = []
    for pair in PAIRS:
        left, right, gt = data[pair]
        h, w = gt.shape
        for mode_name, mode in MODES:
            sgbm = cv2.StereoSGBM_create(mode=mode, **PARAMS)
            raw = sgbm.compute(left, right)  # warm-up
            times = []
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                raw = sgbm.compute(left, right)
                times.append(time.perf_counter() - t0)
            med = statistics.median(times)
            d = raw.astype(np.float32) / 16.0
            bad1, bad2, invalid, n = metrics(d, gt)
            mdes = w * h * NUM_DISP / med / 1e6
            rows.append((pair, mode_name, bad1, bad2, invalid, med * 1e3, mdes, w, h, n))
            if args.save_dir:
                write_pfm(os.path.join(args.save_dir, f"{pair}-{mode_name}.pfm"), d)

    print(f"{'pair':<6} {'mode':<10} {'bad1%':>7} {'bad2%':>7} {'invalid%':>9} {'ms':>8} {'Mde/s':>8}")
    for pair, mode, b1, b2, inv, ms, mdes, *_ in rows:
        print(f"{pair:<6} {mode:<10} {b1 * 100:7.2f} {b2 * 100:7.2f} {inv * 100:9.2f} {ms:8.1f} {mdes:8.1f}")
    print("csv,pair,mode,bad1_pct,bad2_pct,invalid_pct,ms,mde_per_s,width,height,evaluated,threads")
    for pair, mode, b1, b2, inv, ms, mdes, w, h, n in rows:
        print(f"csv,{pair},{mode},{b1 * 100:.2f},{b2 * 100:.2f},{inv * 100:.2f},{ms:.2f},{mdes:.1f},"
              f"{w},{h},{n},{args.threads}")
    if args.save_dir:
        print(f"# disparities written to {args.save_dir}/<pair>-<mode>.pfm (invalid = +inf)")


if __name__ == "__main__":
    main()
