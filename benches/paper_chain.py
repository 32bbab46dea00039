#!/usr/bin/env python3
"""The paper's key-point chain (Nusantika, Xiao, Hu 2024) written the plain way, in Python with
OpenCV, as a user who does not pick icesight would write it: the side-by-side anchor of
`icesight bench --anchor` (issue 8). Not shipped; run by tools/bench.sh in its own venv.

Stages, on the full-resolution colour image as the paper describes them:
  load        cv2.imread of both images (reported, not counted in total_ms)
  preprocess  BGR -> RGB, resize by --scale
  msr         multiscale retinex, Gaussian scales 15 / 80 / 250 px, per channel, stretched to 0..255
  clahe       CLAHE (clip 2, 8x8 tiles) on L of Lab
  unsharp     unsharp mask, Gaussian sigma 2 px, amount 1
  wavelet     PyWavelets Haar, 2 levels, soft threshold 1.5 sigma (sigma from the finest HH by MAD)
  bilateral   cv2.bilateralFilter d 5, sigma colour 20, sigma space 3
  guided      cv2.ximgproc.guidedFilter radius 4, eps 100, self-guided
  crop        grey, Otsu, connected components, bounding box of the largest elongated one + 24 px
  detect      ORB (3000) and SIFT (4000, contrast 0.04) on the grey crop
  match       brute force, Hamming for ORB and L2 for SIFT, Lowe's ratio 0.75, sorted by distance
  refine      MAGSAC homography at thresholds 1, 2, 3, 5 px, the one with most inliers kept

Writes JSON: {"python", "opencv", "runs": [{"pair", "stages_ms", "total_ms", "kept"}]} where kept
are the inlier matches [x_left, y_left, x_right, y_right] in input pixels.

  python benches/paper_chain.py --json OUT.json SCENE_DIR [SCENE_DIR ...]
"""
import argparse
import json
import os
import platform
import sys
import time

import cv2
import numpy as np
import pywt


def msr(img, sigmas=(15.0, 80.0, 250.0)):
    f = img.astype(np.float32) + 1.0
    logf = np.log(f)
    r = np.zeros_like(f)
    for s in sigmas:
        r += logf - np.log(cv2.GaussianBlur(f, (0, 0), s))
    r /= len(sigmas)
    out = np.empty_like(img)
    for c in range(r.shape[2]):
        ch = r[:, :, c]
        m, sd = ch.mean(), ch.std() + 1e-12
        out[:, :, c] = np.clip((ch - (m - 3 * sd)) / (6 * sd) * 255.0, 0, 255).astype(np.uint8)
    return out


def clahe(img):
    lab = cv2.cvtColor(img, cv2.COLOR_RGB2LAB)
    l, a, b = cv2.split(lab)
    l = cv2.createCLAHE(clipLimit=2.0, tileGridSize=(8, 8)).apply(l)
    return cv2.cvtColor(cv2.merge((l, a, b)), cv2.COLOR_LAB2RGB)


def unsharp(img, sigma=2.0, amount=1.0):
    blur = cv2.GaussianBlur(img, (0, 0), sigma)
    return cv2.addWeighted(img, 1.0 + amount, blur, -amount, 0)


def wavelet(img, levels=2, k=1.5):
    out = np.empty_like(img)
    for c in range(img.shape[2]):
        ch = img[:, :, c].astype(np.float64)
        coeffs = pywt.wavedec2(ch, "haar", level=levels)
        sigma = np.median(np.abs(coeffs[-1][2])) / 0.6745
        t = k * sigma
        coeffs = [coeffs[0]] + [tuple(pywt.threshold(d, t, mode="soft") for d in level) for level in coeffs[1:]]
        rec = pywt.waverec2(coeffs, "haar")[: ch.shape[0], : ch.shape[1]]
        out[:, :, c] = np.clip(rec, 0, 255).astype(np.uint8)
    return out


def bilateral(img):
    return cv2.bilateralFilter(img, 5, 20, 3)


def guided(img):
    return cv2.ximgproc.guidedFilter(img, img, 4, 100.0)


def crop(img, margin=24):
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    h, w = grey.shape
    best = None
    for polarity in (cv2.THRESH_BINARY, cv2.THRESH_BINARY_INV):
        _, binary = cv2.threshold(grey, 0, 255, polarity | cv2.THRESH_OTSU)
        n, _, stats, _ = cv2.connectedComponentsWithStats(binary)
        for i in range(1, n):
            x, y, bw, bh, area = stats[i]
            if bw * bh >= 0.9 * w * h:
                continue  # the background
            elongation = max(bw, bh) / max(1, min(bw, bh))
            score = area * min(elongation, 10.0)
            if best is None or score > best[0]:
                best = (score, x, y, bw, bh)
    if best is None:
        return img, (0, 0)
    _, x, y, bw, bh = best
    x0, y0 = max(0, x - margin), max(0, y - margin)
    x1, y1 = min(w, x + bw + margin), min(h, y + bh + margin)
    return img[y0:y1, x0:x1], (x0, y0)


ORB = None
SIFT = None


def detect(img):
    grey = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    ko, do = ORB.detectAndCompute(grey, None)
    ks, ds = SIFT.detectAndCompute(grey, None)
    return (ko, do), (ks, ds)


def ratio_matches(d1, d2, norm):
    if d1 is None or d2 is None or len(d1) < 2 or len(d2) < 2:
        return []
    knn = cv2.BFMatcher(norm).knnMatch(d1, d2, k=2)
    return [m for m, n in (p for p in knn if len(p) == 2) if m.distance < 0.75 * n.distance]


def match(fl, fr):
    (kol, dol), (ksl, dsl) = fl
    (kor, dor), (ksr, dsr) = fr
    out = [(m, kol, kor) for m in ratio_matches(dol, dor, cv2.NORM_HAMMING)]
    out += [(m, ksl, ksr) for m in ratio_matches(dsl, dsr, cv2.NORM_L2)]
    out.sort(key=lambda t: t[0].distance)
    return [(kl[m.queryIdx].pt, kr[m.trainIdx].pt) for m, kl, kr in out]


def refine(pairs, offl, offr):
    if len(pairs) < 4:
        return []
    src = np.float32([[p[0] + offl[0], p[1] + offl[1]] for p, _ in pairs])
    dst = np.float32([[q[0] + offr[0], q[1] + offr[1]] for _, q in pairs])
    best = None
    for thr in (1.0, 2.0, 3.0, 5.0):
        _, mask = cv2.findHomography(src, dst, cv2.USAC_MAGSAC, thr, maxIters=5000, confidence=0.999)
        if mask is not None and (best is None or mask.sum() > best.sum()):
            best = mask
    if best is None:
        return []
    keep = best.ravel().astype(bool)
    return [[float(a[0]), float(a[1]), float(b[0]), float(b[1])] for a, b, k in zip(src, dst, keep) if k]


def run_pair(scene, scale):
    t = {}
    t0 = time.perf_counter()
    left = cv2.imread(os.path.join(scene, "left.png"), cv2.IMREAD_COLOR)
    right = cv2.imread(os.path.join(scene, "right.png"), cv2.IMREAD_COLOR)
    if left is None or right is None:
        raise SystemExit(f"{scene}: left.png or right.png unreadable")
    t["load"] = (time.perf_counter() - t0) * 1e3
    imgs = [left, right]
    offsets = [(0, 0), (0, 0)]

    def stage(name, f):
        s = time.perf_counter()
        for i in range(2):
            imgs[i] = f(imgs[i])
        t[name] = (time.perf_counter() - s) * 1e3

    def prep(img):
        rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
        return rgb if scale == 1.0 else cv2.resize(rgb, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)

    stage("preprocess", prep)
    stage("msr", msr)
    stage("clahe", clahe)
    stage("unsharp", unsharp)
    stage("wavelet", wavelet)
    stage("bilateral", bilateral)
    stage("guided", guided)
    s = time.perf_counter()
    for i in range(2):
        imgs[i], offsets[i] = crop(imgs[i])
    t["crop"] = (time.perf_counter() - s) * 1e3
    s = time.perf_counter()
    feats = [detect(im) for im in imgs]
    t["detect"] = (time.perf_counter() - s) * 1e3
    s = time.perf_counter()
    pairs = match(feats[0], feats[1])
    t["match"] = (time.perf_counter() - s) * 1e3
    s = time.perf_counter()
    kept = refine(pairs, offsets[0], offsets[1])
    t["refine"] = (time.perf_counter() - s) * 1e3
    # Back to input pixels (the resize scaled them).
    kept = [[(v + 0.5) / scale - 0.5 for v in k] for k in kept]
    total = sum(v for k, v in t.items() if k != "load")
    return {"pair": os.path.basename(os.path.normpath(scene)), "stages_ms": t, "total_ms": total, "kept": kept}


def main():
    global ORB, SIFT
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("scenes", nargs="+", help="scene folders holding left.png and right.png")
    ap.add_argument("--json", required=True, help="output file")
    ap.add_argument("--scale", type=float, default=1.0, help="resize factor (the paper's s)")
    ap.add_argument("--repeat", type=int, default=1, help="runs per pair")
    ap.add_argument("--threads", type=int, default=2, help="cv2.setNumThreads")
    a = ap.parse_args()
    cv2.setNumThreads(a.threads)
    ORB = cv2.ORB_create(nfeatures=3000)
    SIFT = cv2.SIFT_create(nfeatures=4000, contrastThreshold=0.04)
    runs = []
    for scene in a.scenes:
        for _ in range(a.repeat):
            r = run_pair(scene, a.scale)
            print(f"paper_chain.py: {r['pair']}: {r['total_ms']:.0f} ms, {len(r['kept'])} kept", file=sys.stderr)
            runs.append(r)
    out = {"python": platform.python_version(), "opencv": cv2.__version__, "pywavelets": pywt.__version__, "threads": a.threads, "runs": runs}
    with open(a.json, "w") as f:
        json.dump(out, f)


if __name__ == "__main__":
    main()
