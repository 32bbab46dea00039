"""Reference pixels from OpenCV's own decoders (cv2.imread, IMREAD_COLOR and IMREAD_GRAYSCALE).

Usage: python decode_reference.py OUT_DIR < list of image paths (one a line)
Writes OUT_DIR/<n>.colour and OUT_DIR/<n>.grey (the raw pixel bytes, rows packed) for the n-th
path and prints "<n> <width> <height>" per file, or "<n> none" when cv2 cannot read it.
"""
import sys

import cv2

out = sys.argv[1]
for n, line in enumerate(sys.stdin):
    path = line.rstrip("\n")
    colour = cv2.imread(path, cv2.IMREAD_COLOR)
    grey = cv2.imread(path, cv2.IMREAD_GRAYSCALE)
    if colour is None or grey is None:
        print(n, "none")
        continue
    colour.tofile(f"{out}/{n}.colour")
    grey.tofile(f"{out}/{n}.grey")
    print(n, colour.shape[1], colour.shape[0])
