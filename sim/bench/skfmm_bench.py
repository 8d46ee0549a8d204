"""scikit-fmm side of `aim bench mapping`.

Reads a uint8 mask (1 = passable) of shape (H, W), row-major, and a source cell;
initialises phi = +1 everywhere and -1 at the source cell (so the zero level set
lies half a cell around the source centre), masks impassable cells, runs
skfmm.distance with first-order differences and unit spacing, times it, and
writes the distances (float64, NaN where masked or unreached).
"""
import sys
import time

import numpy as np
import skfmm

mask_path, h, w, sx, sy, out_path, repeats = sys.argv[1:8]
h, w, sx, sy, repeats = int(h), int(w), int(sx), int(sy), int(repeats)
passable = np.fromfile(mask_path, dtype=np.uint8).reshape(h, w).astype(bool)
phi = np.ones((h, w))
phi[sy, sx] = -1.0
phi = np.ma.MaskedArray(phi, ~passable)
times = []
d = None
for _ in range(repeats):
    t = time.perf_counter()
    d = skfmm.distance(phi, dx=1.0, order=1)
    times.append(time.perf_counter() - t)
out = np.ma.filled(d.astype(np.float64), np.nan)
out.tofile(out_path)
times.sort()
print(f"{times[len(times) // 2] * 1e3:.4f}")
