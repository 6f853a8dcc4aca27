#!/usr/bin/env python3
"""Side-by-side timing and accuracy: weldstereo vs OpenCV StereoSGBM 3WAY and StereoBM(15).

Run through compare_opencv.sh (it makes a throwaway venv). Times are medians of --repeat runs of
the matcher only (no file I/O), one thread, on the same machine. The machines are shared and
their load drifts, so each scene is measured in --rounds interleaved rounds (OpenCV, then
weldstereo); the ratio printed is the median of the per-round ratios, with its range.
"""
import argparse, json, os, subprocess, sys, tempfile, time
import numpy as np
import cv2

SCENES = {"tsukuba": 16, "venus": 32, "motorcycle": 80}


def read_pfm(path):
    with open(path, "rb") as f:
        assert f.readline().strip() == b"Pf"
        w, h = map(int, f.readline().split())
        scale = float(f.readline())
        data = np.fromfile(f, "<f4" if scale < 0 else ">f4", w * h).reshape(h, w)
    return np.flipud(data)


def bad2(disp, gt):
    known = np.isfinite(gt)
    ok = np.isfinite(disp) & (np.abs(disp - gt) <= 2.0)
    return 1.0 - (ok & known).sum() / known.sum()


def opencv(left, right, num, repeat):
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=num, blockSize=5, P1=200, P2=800,
                                 disp12MaxDiff=1, uniquenessRatio=10, speckleWindowSize=100,
                                 speckleRange=2, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    bm = cv2.StereoBM_create(numDisparities=num, blockSize=15)
    out = {}
    for name, m in (("sgbm3way", sgbm), ("bm15", bm)):
        times = []
        for _ in range(repeat):
            t = time.perf_counter()
            d = m.compute(left, right)
            times.append((time.perf_counter() - t) * 1e3)
        d = d.astype(np.float32) / 16.0
        d[d < 0] = np.inf
        out[name] = (float(np.median(times)), d)
    return out


def ours(exe, data, scene, num, mode, repeat, tmp):
    pfm = os.path.join(tmp, f"{scene}-{mode}.pfm")
    stats = os.path.join(tmp, f"{scene}-{mode}.json")
    subprocess.run([exe, "disparity", "--left", f"{data}/{scene}/left.png", "--right",
                    f"{data}/{scene}/right.png", "--num-disp", str(num), "--mode", mode,
                    "--repeat", str(repeat), "--out", pfm, "--stats-json", stats],
                   check=True, stdout=subprocess.DEVNULL)
    with open(stats) as f:
        return json.load(f)["compute_ms_median"], read_pfm(pfm)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--exe", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--repeat", type=int, default=15)
    ap.add_argument("--rounds", type=int, default=5)
    a = ap.parse_args()
    cv2.setNumThreads(1)
    print(f"OpenCV {cv2.__version__}, one thread; {a.rounds} rounds of median-of-{a.repeat}")
    print(f"{'scene':<11}{'method':<18}{'ms':>8}{'bad-2':>8}{'ratio':>8}  ratio range")
    with tempfile.TemporaryDirectory() as tmp:
        for scene, num in SCENES.items():
            gt = read_pfm(f"{a.data}/{scene}/gt_disp.pfm")
            left = cv2.imread(f"{a.data}/{scene}/left.png", cv2.IMREAD_GRAYSCALE)
            right = cv2.imread(f"{a.data}/{scene}/right.png", cv2.IMREAD_GRAYSCALE)
            rows = {("sgm", "sgbm3way"): [], ("local", "bm15"): []}
            for _ in range(a.rounds):
                cv = opencv(left, right, num, a.repeat)
                for (mode, ref), got in rows.items():
                    ms, d = ours(a.exe, a.data, scene, num, mode, a.repeat, tmp)
                    got.append((ms, d, cv[ref][0], cv[ref][1]))
            for (mode, ref), got in rows.items():
                ratios = sorted(ms / ref_ms for ms, _, ref_ms, _ in got)
                ms = float(np.median([g[0] for g in got]))
                ref_ms = float(np.median([g[2] for g in got]))
                d, ref_d = got[-1][1], got[-1][3]
                print(f"{scene:<11}{'opencv ' + ref:<18}{ref_ms:8.2f}{bad2(ref_d, gt):8.3f}")
                print(f"{scene:<11}{'weldstereo ' + mode:<18}{ms:8.2f}{bad2(d, gt):8.3f}"
                      f"{float(np.median(ratios)):8.2f}  {ratios[0]:.2f}-{ratios[-1]:.2f}")


if __name__ == "__main__":
    sys.exit(main())
