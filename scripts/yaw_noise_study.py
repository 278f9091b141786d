#!/usr/bin/env python3
"""The yaw rate's variation within 5 s segments, standing and driving (numpy).

For `classical.kinematic_min_yaw_std_rad_s`: each drive is levelled with a
20 s centred mean of the specific force, the vertical rate is decimated to
20 Hz, passed through the estimator's 0.5 s moving average and cut into the
kinematic fit's 5 s segments. Each segment's standard deviation of the yaw
rate is labelled by the GNSS reference speed over it (standing: below
0.3 m/s throughout; driving: above 1.5 m/s throughout; the speed only labels
here, no estimator reads it). Prints the percentiles of both per subset of
the split file and per drive for the standing segments.

Usage: scripts/yaw_noise_study.py [DATA_DIR] [SUBSETS] (default ../shared/data
train,val). Needs numpy.
"""
import json, os, sys
import numpy as np

data = sys.argv[1] if len(sys.argv) > 1 else "../shared/data"
subsets = (sys.argv[2] if len(sys.argv) > 2 else "train,val").split(",")
split = json.load(open("models/split.json"))
manifest = {os.path.basename(d["file"])[:-4]: d for d in json.load(open(os.path.join(data, "manifest.json")))}


def mavg(x, n, centred=True):
    k = np.ones(n)
    if centred:
        one = np.convolve(np.ones(len(x)), k, mode="same")
        return np.apply_along_axis(lambda c: np.convolve(c, k, mode="same") / one, 0, x) if x.ndim > 1 else np.convolve(x, k, mode="same") / one
    return np.convolve(x, k)[: len(x)] / np.minimum(np.arange(1, len(x) + 1), n)


for sub in subsets:
    stand, drive = [], []
    for name in split[sub]:
        d = manifest[name]
        a = np.genfromtxt(os.path.join(data, d["file"]), delimiter=",", names=True)
        a = a[np.argsort(a["t_s"], kind="stable")]
        if "speed_m_s" not in a.dtype.names:
            continue
        acc = np.stack([a["acc_x_m_s2"], a["acc_y_m_s2"], a["acc_z_m_s2"]], 1)
        gyr = np.stack([a["gyro_x_rad_s"], a["gyro_y_rad_s"], a["gyro_z_rad_s"]], 1)
        ok = np.isfinite(acc).all(1) & np.isfinite(gyr).all(1)
        acc, gyr, sp = acc[ok], gyr[ok], a["speed_m_s"][ok]
        rate = d["rate_hz"]
        g = mavg(acc, int(rate * 20))
        z = g / np.linalg.norm(g, axis=1, keepdims=True)
        wz = (gyr * z).sum(1)
        k = max(1, int(round(rate / 20)))
        n = len(wz) // k
        wz = wz[: n * k].reshape(n, k).mean(1)
        sp = sp[: n * k].reshape(n, k)
        wz = mavg(wz, 10, centred=False)
        own = []
        for i in range(0, n - 100, 100):
            s = sp[i : i + 100]
            if not np.isfinite(s).all():
                continue
            std = wz[i : i + 100].std()
            if s.max() < 0.3:
                stand.append(std)
                own.append(std)
            elif s.min() > 1.5:
                drive.append(std)
        if own:
            print(f"  {sub} {name}: {len(own)} standing segments, yaw-rate std median {np.median(own):.4f}, max {max(own):.4f} rad/s")
    for label, v in (("standing", stand), ("driving", drive)):
        v = np.array(v)
        if len(v):
            q = np.percentile(v, [1, 5, 10, 50, 90, 95, 99])
            print(f"{sub} {label}: {len(v)} segments; percentiles 1/5/10/50/90/95/99: " + " ".join(f"{x:.4f}" for x in q) + f"; max {v.max():.4f}")
