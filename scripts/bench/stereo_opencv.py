#!/usr/bin/env python3
"""OpenCV StereoSGBM baseline on every Middlebury pair of a folder.

Runs every StereoSGBM mode with the usual OpenCV sample settings, and SGBM followed by the WLS
filter (opencv-contrib's ximgproc, with its right matcher), and prints, per (pair, mode),
bad-1 / bad-2 / invalid / wrong percentages, the median compute() time and the throughput in
million disparity evaluations per second. The pair layouts, disparity ranges and metric
definitions are the ones iolite's `eval-stereo` uses; they are printed in the header:

  2003 (im2.png, im6.png, disp2.png = disparity x 4)                  64 disparities
  2005 third size (view1.png, view5.png, disp1.png = x 3, < 560 wide)  96
  2005/2006 half size (view1.png, view5.png, disp1.png = x 2)          128
  2014 (im0.png, im1.png, disp0.pfm, inf unknown)                     64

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

MODES = [
    ("SGBM", cv2.StereoSGBM_MODE_SGBM),
    ("HH", cv2.StereoSGBM_MODE_HH),
    ("SGBM_3WAY", cv2.StereoSGBM_MODE_SGBM_3WAY),
    ("HH4", cv2.StereoSGBM_MODE_HH4),
]
BLOCK = 5
CHANNELS = 3
# The WLS filter's usual settings (OpenCV's disparity_filtering sample).
WLS_LAMBDA = 8000.0
WLS_SIGMA = 1.5


def params(num_disp):
    return dict(
        minDisparity=0,
        numDisparities=num_disp,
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


def read_pfm(path):
    with open(path, "rb") as f:
        if f.readline().strip() != b"Pf":
            die(f"{path} is not a grey PFM")
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        data = np.frombuffer(f.read(), dtype="<f4" if scale < 0 else ">f4")
    return np.flipud(data.reshape(h, w)).astype(np.float64)


def layout(folder):
    """(left, right, truth file, scale or None for PFM, disparities) of a pair folder."""
    has = lambda f: os.path.isfile(os.path.join(folder, f))
    if has("im2.png"):
        return "im2.png", "im6.png", "disp2.png", 4.0, 64
    if has("view1.png"):
        w = cv2.imread(os.path.join(folder, "view1.png"), cv2.IMREAD_GRAYSCALE).shape[1]
        return ("view1.png", "view5.png", "disp1.png") + ((3.0, 96) if w < 560 else (2.0, 128))
    if has("im0.png"):
        return "im0.png", "im1.png", "disp0.pfm", None, 64
    return None


def load_pair(folder):
    left_f, right_f, truth_f, scale, num_disp = layout(folder)
    paths = [os.path.join(folder, f) for f in (left_f, right_f, truth_f)]
    for p in paths:
        if not os.path.isfile(p):
            die(f"missing dataset file {p}")
    left = cv2.imread(paths[0], cv2.IMREAD_COLOR)
    right = cv2.imread(paths[1], cv2.IMREAD_COLOR)
    if scale is None:
        gt = read_pfm(paths[2])
        gt[~np.isfinite(gt)] = 0.0
    else:
        raw = cv2.imread(paths[2], cv2.IMREAD_UNCHANGED)
        if raw is None:
            die(f"cannot decode {paths[2]}")
        if raw.ndim == 3:  # a ground truth saved as RGB: all channels equal
            raw = raw[:, :, 0]
        gt = raw.astype(np.float64) / scale
    if left is None or right is None:
        die(f"cannot decode the images of {folder}")
    if left.shape != right.shape or left.shape[:2] != gt.shape:
        die(f"{folder}: size mismatch left {left.shape} right {right.shape} gt {gt.shape}")
    return left, right, gt, num_disp


def metrics(d, gt):
    """d: float disparity (pixels, < 0 missing), gt: float ground truth (0 = unknown)."""
    evaluated = gt > 0
    n = int(evaluated.sum())
    if n == 0:
        die("ground truth has no known pixel")
    de = d[evaluated].astype(np.float64)
    ge = gt[evaluated]
    missing = ~np.isfinite(de) | (de < 0)
    err = np.where(missing, np.inf, np.abs(de - ge))
    bad1 = np.count_nonzero(err > 1.0) / n
    bad2 = np.count_nonzero(err > 2.0) / n
    invalid = np.count_nonzero(missing) / n
    return bad1, bad2, invalid, n


def write_pfm(path, d):
    """PFM grey float32, rows bottom-to-top; missing pixels (d < 0) as +inf."""
    out = d.astype(np.float32).copy()
    out[~np.isfinite(out) | (out < 0)] = np.inf
    h, w = out.shape
    with open(path, "wb") as f:
        f.write(f"Pf\n{w} {h}\n-1.0\n".encode("ascii"))
        f.write(np.ascontiguousarray(out[::-1]).astype("<f4").tobytes())


def timed(run, repeat):
    out = run()  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = run()
        times.append(time.perf_counter() - t0)
    return out, statistics.median(times)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default=None,
                    help="folder of pair folders (default: $DATASET or "
                         "../shared/data/stereo/middlebury relative to the repo root)")
    ap.add_argument("--threads", type=int, default=2, help="cv2.setNumThreads (default 2)")
    ap.add_argument("--repeat", type=int, default=7,
                    help="timed runs after one warm-up; the median is reported (default 7)")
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
    if not hasattr(cv2, "ximgproc"):
        die("cv2.ximgproc is missing: install opencv-contrib-python-headless")

    names = sorted(n for n in os.listdir(dataset)
                   if os.path.isdir(os.path.join(dataset, n)) and layout(os.path.join(dataset, n)))
    if not names:
        die(f"{dataset} holds no pair folders")
    data = {n: load_pair(os.path.join(dataset, n)) for n in names}  # fails before any output
    cv2.setNumThreads(args.threads)

    print(f"# OpenCV StereoSGBM baseline: OpenCV {cv2.__version__} (contrib), numpy {np.__version__}, "
          f"Python {platform.python_version()}, cv2 threads {cv2.getNumThreads()} "
          f"(--threads {args.threads}), {os.cpu_count()} CPUs")
    print(f"# dataset: {dataset}: {', '.join(names)}")
    print("# params: " + ", ".join(f"{k}={v}" for k, v in params("N").items())
          + f"  (N per pair; input: 3-channel BGR as loaded by cv2.imread); "
          f"SGBM+WLS: SGBM, its right matcher, DisparityWLSFilter lambda {WLS_LAMBDA} sigma {WLS_SIGMA}")
    print("# metrics: evaluated = pixels with gt > 0; d = compute() / 16.0; missing = d < 0;"
          " bad-k = (missing or |d - gt| > k) / evaluated; invalid = missing / evaluated;"
          " wrong = bad2 - invalid")
    print(f"# time: median of {args.repeat} runs after one warm-up;"
          " Mde/s = width*height*numDisparities / median_s / 1e6")

    rows = []
    for name in names:
        left, right, gt, num_disp = data[name]
        h, w = gt.shape
        for mode_name, mode in MODES:
            sgbm = cv2.StereoSGBM_create(mode=mode, **params(num_disp))
            raw, med = timed(lambda: sgbm.compute(left, right), args.repeat)
            d = raw.astype(np.float32) / 16.0
            rows.append((name, mode_name, num_disp, *metrics(d, gt), med, w, h))
            if args.save_dir:
                write_pfm(os.path.join(args.save_dir, f"{name}-{mode_name}.pfm"), d)
        # SGBM then WLS: the filled, edge-aware result (every pixel gets a value).
        sgbm = cv2.StereoSGBM_create(mode=cv2.StereoSGBM_MODE_SGBM, **params(num_disp))
        right_matcher = cv2.ximgproc.createRightMatcher(sgbm)
        wls = cv2.ximgproc.createDisparityWLSFilter(sgbm)
        wls.setLambda(WLS_LAMBDA)
        wls.setSigmaColor(WLS_SIGMA)

        def filtered():
            dl = sgbm.compute(left, right)
            dr = right_matcher.compute(right, left)
            return wls.filter(dl, left, disparity_map_right=dr)

        raw, med = timed(filtered, args.repeat)
        d = raw.astype(np.float32) / 16.0
        rows.append((name, "SGBM+WLS", num_disp, *metrics(d, gt), med, w, h))
        if args.save_dir:
            write_pfm(os.path.join(args.save_dir, f"{name}-SGBM+WLS.pfm"), d)

    print(f"{'pair':<10} {'mode':<10} {'disp':>5} {'bad1%':>7} {'bad2%':>7} {'invalid%':>9} "
          f"{'wrong%':>7} {'ms':>8} {'Mde/s':>8}")
    for name, mode, nd, b1, b2, inv, n, med, w, h in rows:
        print(f"{name:<10} {mode:<10} {nd:>5} {b1 * 100:7.2f} {b2 * 100:7.2f} {inv * 100:9.2f} "
              f"{(b2 - inv) * 100:7.2f} {med * 1e3:8.1f} {w * h * nd / med / 1e6:8.1f}")
    print("csv,pair,mode,disparities,bad1_pct,bad2_pct,invalid_pct,wrong_pct,ms,mde_per_s,width,height,evaluated,threads")
    for name, mode, nd, b1, b2, inv, n, med, w, h in rows:
        print(f"csv,{name},{mode},{nd},{b1 * 100:.2f},{b2 * 100:.2f},{inv * 100:.2f},{(b2 - inv) * 100:.2f},"
              f"{med * 1e3:.2f},{w * h * nd / med / 1e6:.1f},{w},{h},{n},{args.threads}")
    if args.save_dir:
        print(f"# disparities written to {args.save_dir}/<pair>-<mode>.pfm (invalid = +inf)")


if __name__ == "__main__":
    main()
