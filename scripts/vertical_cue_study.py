#!/usr/bin/env python3
"""Offline check of the vertical-curvature sign cue on whole drives (numpy).

Over crests and dips a car pitches with the road: a_z = v*q, q the nose-up
pitch rate, so the sum of a_z * omega_h (both band-passed) points to the
vehicle's right and R90 of it points forward. This script levels each drive
with a 20 s centred mean of the specific force, band-passes a_z and the
horizontal rates with centred boxes (high-pass HP s, low-pass LP s), and
prints per drive: the angle error of R90*sum against the manifest's mounting,
and the share of 10 s blocks whose component along the true forward axis is
positive. It is a non-causal, whole-drive analysis: the estimator's causal
version is `--vertical-variance-scale` (docs/estimator-notes.md, "Vertical-curvature evidence").

Usage: scripts/vertical_cue_study.py [DATA_DIR] [HP_S] [LP_S] [SPLIT_JSON]
(defaults ../shared/data 10 0.5 models/split.json). Needs numpy.
"""
import json
import os
import sys

import numpy as np

data = sys.argv[1] if len(sys.argv) > 1 else "../shared/data"
hp = float(sys.argv[2]) if len(sys.argv) > 2 else 10.0
lp = float(sys.argv[3]) if len(sys.argv) > 3 else 0.5
split_file = sys.argv[4] if len(sys.argv) > 4 else "models/split.json"
manifest = {d["file"]: d for d in json.load(open(os.path.join(data, "manifest.json")))}
split = json.load(open(split_file)) if os.path.exists(split_file) else {}
subset = {n: k for k in ("train", "val", "test") for n in split.get(k, [])}


def mavg(x, n):
    """Centred moving average of n samples, normalised at the ends."""
    if n <= 1:
        return x
    k = np.ones(n)
    one = np.convolve(np.ones(len(x)), k, mode="same")
    f = lambda c: np.convolve(c, k, mode="same") / one
    return np.apply_along_axis(f, 0, x) if x.ndim > 1 else f(x)


def load(path):
    a = np.genfromtxt(path, delimiter=",", names=True)
    a = a[np.argsort(a["t_s"], kind="stable")]
    acc = np.stack([a["acc_x_m_s2"], a["acc_y_m_s2"], a["acc_z_m_s2"]], 1)
    gyr = np.stack([a["gyro_x_rad_s"], a["gyro_y_rad_s"], a["gyro_z_rad_s"]], 1)
    ok = np.isfinite(acc).all(1) & np.isfinite(gyr).all(1)
    return a["t_s"][ok], acc[ok], gyr[ok]


right = total = 0
for f in sorted(manifest):
    d = manifest[f]
    name = os.path.basename(f)[:-4]
    truth = d["mount_yaw_deg"] if d["mount_known"] else d.get("ref_mount_yaw_deg")
    if truth is None:
        continue
    t, acc, gyr = load(os.path.join(data, f))
    rate = d["rate_hz"]
    g = mavg(acc, int(rate * 20))
    z = g / np.linalg.norm(g, axis=1, keepdims=True)
    x = np.array([1.0, 0, 0]) - z * z[:, :1]
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    az, wx, wy = (acc * z).sum(1), (gyr * x).sum(1), (gyr * y).sum(1)
    bp = lambda s: mavg(s - mavg(s, int(rate * hp)), max(1, int(rate * lp)))
    az, wx, wy = bp(az), bp(wx), bp(wy)
    m = np.array([(az * wx).sum(), (az * wy).sum()]) / rate
    err = (np.degrees(np.arctan2(m[1], m[0])) + 90 - truth + 180) % 360 - 180
    right += abs(err) < 90
    total += 1
    fwd = np.radians(truth)
    blocks = []
    for b in range(int(len(t) / (rate * 10))):
        s = slice(int(b * rate * 10), int((b + 1) * rate * 10))
        blocks.append(-(az[s] * wy[s]).sum() * np.cos(fwd) + (az[s] * wx[s]).sum() * np.sin(fwd) > 0)
    print(f"{subset.get(name, '?'):5s} {name[:34]:34s} {t[-1]:6.0f} s  |sum| {np.hypot(*m):.4f}  "
          f"angle error {err:7.1f} deg  10 s blocks with the right sign {np.mean(blocks):.2f} of {len(blocks)}")
print(f"right sign (|error| < 90 deg) on {right} of {total} drives")
