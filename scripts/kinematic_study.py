#!/usr/bin/env python3
"""Offline check of the kinematic least-squares fit on whole drives (numpy).

A car's horizontal specific force in its own frame is a_long = ds/dt and
a_lat = s*omega_z, with s the speed. Per segment of SEG seconds (env SEG,
default 10) the forward acceleration is integrated into a speed with an
unknown start speed; the residual l.a_h - (s0 + u.A)*omega_z is linear in
(u_x, u_y, s0), so the fit is the least eigenvector of a 2x2 form after s0
is eliminated, and the sign is the one that makes the fitted speed positive.
This script levels each drive with a 20 s centred mean, decimates to 20 Hz
and prints per drive the whole-drive error of the turn statistic (sum of
a_h*omega_z turned by -90 deg) and of the kinematic fit, against the
manifest's mounting. Non-causal; the estimator's causal version is
`classical.method = "kinematic"` or `"both"` (docs/estimator-notes.md, "Kinematic fit").

Usage: scripts/kinematic_study.py [DATA_DIR]   (SEG=5 for 5 s segments; HP=1
removes each segment's mean a_h first). Needs numpy.
"""
import json, os, sys
import numpy as np
SEG=float(os.environ.get('SEG','10')); HP=os.environ.get('HP')
data_arg = sys.argv[1:2]
sys.argv = [sys.argv[0]] + data_arg
exec(open(os.path.join(os.path.dirname(os.path.abspath(__file__)), 'vertical_cue_study.py')).read().split("right = total = 0")[0])
def wrap(d): return (d+180)%360-180
rows=[]
for f in sorted(manifest):
    d = manifest[f]; name = os.path.basename(f)[:-4]
    truth = d["mount_yaw_deg"] if d["mount_known"] else d.get("ref_mount_yaw_deg")
    if truth is None: continue
    t, acc, gyr = load(os.path.join(data, f)); rate = d["rate_hz"]
    g = mavg(acc, int(rate * 20)); z = g / np.linalg.norm(g, axis=1, keepdims=True)
    x = np.array([1.0, 0, 0]) - z * z[:, :1]; x /= np.linalg.norm(x, axis=1, keepdims=True); y = np.cross(z, x)
    ax, ay, wz = (acc*x).sum(1), (acc*y).sum(1), (gyr*z).sum(1)
    k = max(1,int(round(rate/20))); n=len(ax)//k
    dec = lambda v: v[:n*k].reshape(n,k).mean(1)
    ax,ay,wz = map(dec,(ax,ay,wz)); r=20.0; dt=1/r
    # classical-like turn estimate
    c=np.array([(ax*wz).sum(),(ay*wz).sum()]); turn=wrap(np.degrees(np.arctan2(c[1],c[0]))-90-truth)
    # kinematic LS, per segment
    L=int(SEG*r); Q2=np.zeros((2,2)); sgn=0.0; segs=[]
    for s0 in range(0,n-L//2,L):
        sl=slice(s0,min(n,s0+L))
        a_x,a_y,w=ax[sl],ay[sl],wz[sl]
        if HP: a_x=a_x-a_x.mean(); a_y=a_y-a_y.mean()
        Ax=np.cumsum(a_x)*dt; Ay=np.cumsum(a_y)*dt
        G=np.stack([a_y-w*Ax, -a_x-w*Ay, -w],1)
        Q=G.T@G
        # Schur complement over s0
        if Q[2,2]>1e-9:
            S=Q[:2,:2]-np.outer(Q[:2,2],Q[2,:2])/Q[2,2]
        else: S=Q[:2,:2]
        Q2+=S; segs.append((Q,Ax,Ay,w))
    ev,V=np.linalg.eigh(Q2); u=V[:,0]
    # sign: s0 for each seg; weighted
    vote=0.0
    for Q,Ax,Ay,w in segs:
        if Q[2,2]>1e-9:
            s0=-(Q[2,:2]@u)/Q[2,2]
            vote+= (s0+ (u[0]*Ax+u[1]*Ay).mean())*Q[2,2]
    if vote<0: u=-u
    kin=wrap(np.degrees(np.arctan2(u[1],u[0]))-truth)
    rows.append((name,n/r,turn,kin,ev[1]/max(ev[0],1e-12)))
    print(f"{subset.get(name,'?'):5s} {name[:28]:28s} {n/r:5.0f}s turn {turn:+7.1f} kin {kin:+7.1f} gap {ev[1]/max(ev[0],1e-12):6.2f}")
tr=np.array([abs(r[2]) for r in rows]); kn=np.array([abs(r[3]) for r in rows])
print(f"median |err| turn {np.median(tr):.1f} kin {np.median(kn):.1f}; >30: turn {(tr>30).sum()} kin {(kn>30).sum()} of {len(rows)}")
