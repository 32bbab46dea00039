#!/usr/bin/env python3
"""OpenCV's StereoSGBM on the conductor's band, against the range icesight's measurement found
(issue 14, item 3: "evaluate it against the correlation").

For each stored randomized scene (a folder written by `icesight synth --randomize --seed N DIR`:
left.png, right.png, left_mask.png, calib.yml, truth.json) and icesight's answer on it (one line
of `{"seed": N, "m": <measure --json>}` per scene), the pair is rectified with
cv2.stereoRectify (zero disparity at infinity; a vertical rig is transposed so that SGBM searches
along rows), SGBM runs on the grey pair, and its median disparity over the conductor's own
pixels (the renderer's exact left mask, rectified) in a strip of columns around the image centre
is compared with the truth there: the axis point under the centre column at depth Z, the
median visible surface at Z - 0.866 R (the median of sqrt(1 - u^2) over the band's width). The
search range is 0 .. 2x the true disparity, as an installation's stated distance range would
give it. Printed per class: scenes, SGBM's median and 90th-percentile relative range error and the
share within 1 %, and the same for icesight's distance on the scenes where it gave a number
(and SGBM on just those scenes, and on those where icesight said invalid).

  .venv/bin/python tools/sgbm_eval.py SCENES_ROOT ANSWERS.jsonl [FIRST LAST]
"""
import json
import math
import sys

import cv2
import numpy as np


def rectified(d):
    fs = cv2.FileStorage(f"{d}/calib.yml", cv2.FILE_STORAGE_READ)
    m1, d1, m2, d2 = (fs.getNode(k).mat() for k in ("M1", "D1", "M2", "D2"))
    r, t = fs.getNode("R").mat(), fs.getNode("T").mat()
    w, h = int(fs.getNode("image_width").real()), int(fs.getNode("image_height").real())
    r1, r2, p1, p2, _, _, _ = cv2.stereoRectify(m1, d1, m2, d2, (w, h), r, t, flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    maps = [cv2.initUndistortRectifyMap(m, dd, rr, p, (w, h), cv2.CV_32FC1) for m, dd, rr, p in ((m1, d1, r1, p1), (m2, d2, r2, p2))]
    grey = lambda f, mp, interp: cv2.remap(cv2.imread(f"{d}/{f}", cv2.IMREAD_GRAYSCALE), mp[0], mp[1], interp)
    left, right = grey("left.png", maps[0], cv2.INTER_LINEAR), grey("right.png", maps[1], cv2.INTER_LINEAR)
    mask = grey("left_mask.png", maps[0], cv2.INTER_NEAREST) > 127
    return left, right, mask, r1, p1, p2


def sgbm_disparity(left, right, p2, d_max):
    vertical = abs(p2[1, 3]) > abs(p2[0, 3])
    shift = p2[1, 3] if vertical else p2[0, 3]
    l, r = left, right
    if vertical:
        l, r = l.T.copy(), r.T.copy()
    if shift > 0:  # the second camera on the other side: mirror so that d = x_l - x_r >= 0
        l, r = l[:, ::-1].copy(), r[:, ::-1].copy()
    n = max(16, 16 * math.ceil(d_max / 16))
    block = 5
    sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=n, blockSize=block, P1=8 * block * block, P2=32 * block * block, uniquenessRatio=10, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)
    disp = sgbm.compute(l, r).astype(np.float32) / 16.0
    if shift > 0:
        disp = disp[:, ::-1]
    if vertical:
        disp = disp.T
    return disp


def main():
    root, answers = sys.argv[1], sys.argv[2]
    first, last = (int(sys.argv[3]), int(sys.argv[4])) if len(sys.argv) > 4 else (1, 10**9)
    rows = {}
    for line in open(answers):
        a = json.loads(line)
        s = a["seed"]
        if not first <= s <= last:
            continue
        d = f"{root}/s{s}"
        truth = json.load(open(f"{d}/truth.json"))
        sc = truth["scene"]
        cls = sc["preset"] + (" vertical" if sc.get("vertical_baseline") else " horizontal")
        left, right, mask, r1, p1, p2 = rectified(d)
        f, cx = p1[0, 0], p1[0, 2]
        base = abs(p2[1, 3] if abs(p2[1, 3]) > abs(p2[0, 3]) else p2[0, 3]) / f
        # The axis in the rectified frame, the point of it under the centre column.
        p = r1 @ np.array(sc["axis_point"])
        u = r1 @ np.array(sc["axis_dir"])
        if abs(u[0]) < 1e-6:
            continue
        k = -p[0] / u[0]
        z = p[2] + k * u[2]
        radius = truth["diameter_mm"] / 2000.0
        d_true = f * base / (z - 0.866 * radius)
        disp = sgbm_disparity(left, right, p2, 2.0 * d_true)
        h, w = mask.shape
        cols = np.abs(np.arange(w) - cx) < w / 10
        sel = mask & cols[None, :] & (disp > 0)
        m = a["m"]
        ours = abs(m["distance_m"] / truth["axis_distance_m"] - 1.0) if m.get("quality") in ("ok", "degraded") else None
        theirs = None
        if sel.sum() >= 0.3 * max(int((mask & cols[None, :]).sum()), 1):
            theirs = abs(d_true / float(np.median(disp[sel])) - 1.0)
        rows.setdefault(cls, []).append((theirs, ours))

    def stats(v):
        if not v:
            return "—"
        return f"{100 * float(np.median(v)):.2f} % / {100 * float(np.percentile(v, 90)):.1f} % / {100 * sum(x <= 0.01 for x in v) / len(v):.0f} %"

    print("Relative range error |Δz|/z: median / 90th percentile / share within 1 %")
    print()
    print("| class | scenes | SGBM gives a range (≥ 30 % of the band) | SGBM, all its ranges | icesight numbers | icesight | SGBM on the same scenes | SGBM where icesight says invalid |")
    print("|---|---|---|---|---|---|---|---|")
    everything = []
    for cls in sorted(rows) + ["**all**"]:
        r = everything if cls == "**all**" else rows[cls]
        if cls != "**all**":
            everything += r
        sg = [t for t, _ in r if t is not None]
        ours = [o for _, o in r if o is not None]
        both = [t for t, o in r if o is not None and t is not None]
        refused = [t for t, o in r if o is None and t is not None]
        print(f"| {cls} | {len(r)} | {len(sg)} | {stats(sg)} | {len(ours)} | {stats(ours)} | {stats(both)} ({len(both)}) | {stats(refused)} ({len(refused)}) |")


if __name__ == "__main__":
    main()
