#!/usr/bin/env python3
"""The motion detector against the GNSS reference speed (docs/estimator-notes.md, "A motion detector on averaged signals").

Runs the `motion_study` example of mountnet-core over the train and val drives of
models/split.json (never the test drives) and prints, for the shipped raw detector
and for 0.5 s moving-average variants, the share of moving windows (speed above
1.5 m/s throughout) flagged moving and of stationary windows (speed below 0.3 m/s
throughout) flagged moving. Then the percentiles of the windows' yaw-rate
standard deviation after the 0.5 s moving average, standing and moving, and per
drive for the standing windows that the shipped detector flags moving: what
`classical.kinematic_min_yaw_std_rad_s` compares (docs/estimator-notes.md, "The yaw-rate noise
floor"). The speed only labels windows here; no estimator reads it.

Usage: python3 scripts/motion_study.py [DATA_DIR] [SUBSETS]   (default ../shared/data train,val)
Needs: cargo build --release -p mountnet-core --example motion_study
"""
import csv
import glob
import io
import json
import os
import subprocess
import sys

data = sys.argv[1] if len(sys.argv) > 1 else "../shared/data"
subsets = (sys.argv[2] if len(sys.argv) > 2 else "train,val").split(",")
split = json.load(open("models/split.json"))
names = {n for k in subsets for n in split[k]}
files = sorted(f for f in glob.glob(os.path.join(data, "*", "*.csv")) if os.path.basename(f)[:-4] in names)
if not files:
    sys.exit(f"motion_study: no drive of {','.join(subsets)} found under {data}")
exe = "target/release/examples/motion_study"
if not os.path.exists(exe):
    sys.exit(f"motion_study: {exe} is missing; run cargo build --release -p mountnet-core --example motion_study")
out = subprocess.run([exe, *files], check=True, capture_output=True, text=True).stdout
rows = list(csv.DictReader(io.StringIO(out)))
for r in rows:
    for k in r:
        if k != "drive":
            r[k] = float(r[k])
stationary = [r for r in rows if r["speed_max"] < 0.3]
moving = [r for r in rows if r["speed_min"] > 1.5]
print(f"{len(files)} drives, {len(rows)} windows: {len(moving)} moving, {len(stationary)} stationary")


def share(rs, f):
    return 100.0 * sum(1 for r in rs if f(r)) / max(1, len(rs))


print("detector                              moving flagged moving   stationary flagged moving")
variants = [("raw, 0.02 rad/s, 0.12 m/s2 (shipped)", "gyro_rms", "acc_h_std", 0.02, 0.12)]
variants += [(f"0.5 s average, {g} rad/s, {a} m/s2", "lp_gyro_rms", "lp_acc_h_std", g, a) for g, a in [(0.006, 0.08), (0.006, 0.10), (0.01, 0.10), (0.006, 0.12), (0.01, 0.12)]]
for label, kg, ka, g, a in variants:
    f = lambda r: r[kg] > g or r[ka] > a
    print(f"{label:38s} {share(moving, f):10.2f} %            {share(stationary, f):6.1f} %")


def percentiles(v, qs=(1, 5, 10, 50, 90, 95, 99)):
    v = sorted(v)
    return " ".join(f"{v[min(len(v) - 1, int(q / 100 * len(v)))]:.4f}" for q in qs) if v else "-"


print("\nyaw-rate std after the 0.5 s average, rad/s, percentiles 1/5/10/50/90/95/99 (max)")
for label, rs in (("stationary", stationary), ("moving", moving)):
    v = [r["lp_yaw_std"] for r in rs]
    print(f"{label:10s} {percentiles(v)} ({max(v, default=0):.4f})")
shipped = lambda r: r["gyro_rms"] > 0.02 or r["acc_h_std"] > 0.12
for name in sorted({r["drive"] for r in stationary}):
    v = [r["lp_yaw_std"] for r in stationary if r["drive"] == name and shipped(r)]
    if v:
        print(f"  {name}: {len(v)} stationary windows flagged moving, yaw-rate std median {percentiles(v, (50,))}, max {max(v):.4f}")

# A low-frequency veto (docs/estimator-notes.md, "Tries at the idle answer",
# stop 27, measured, not kept): a window the shipped detector flags moving is
# called still when its 1 s averaged yaw-rate RMS is under Y and its 2 s
# averaged horizontal deviation under A (vehicle dynamics are slow; an idling
# engine's shake is fast).
print("\nlow-frequency veto on the shipped detector   moving windows it loses   stationary flagged moving")
print(f"  none (shipped)                             {0:4d} of {len(moving)}              {sum(1 for r in stationary if shipped(r)):4d} of {len(stationary)}")
for y, a in [(0.001, 0.03), (0.0015, 0.03), (0.002, 0.025), (0.002, 0.03), (0.002, 0.035)]:
    veto = lambda r: r["lf_yaw_rms"] < y and r["lf_acc_h_std"] < a
    lost = sum(1 for r in moving if shipped(r) and veto(r))
    kept = sum(1 for r in stationary if shipped(r) and not veto(r))
    print(f"  {f'Y {y} rad/s, A {a} m/s2':40s}   {lost:4d} of {len(moving)}              {kept:4d} of {len(stationary)}")
