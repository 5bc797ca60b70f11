#!/usr/bin/env python3
"""Two synthetic 10-minute trajectories at 10 Hz (legged-like motion, pose noise 3 mm / 0.034 deg,
b = a * X with b 37 ms late) with motion covariance files, to time every stage of
`lidarcal calibrate` after odometry on an hour-scale input. Usage: bench/long_trajectories.py N OUT_DIR"""
def qmul(a,b):
    ax,ay,az,aw=a; bx,by,bz,bw=b
    return (aw*bx+ax*bw+ay*bz-az*by, aw*by-ax*bz+ay*bw+az*bx, aw*bz+ax*by-ay*bx+az*bw, aw*bw-ax*bx-ay*by-az*bz)
def qconj(q): return (-q[0],-q[1],-q[2],q[3])
def qrot(q,v):
    p=qmul(qmul(q,(v[0],v[1],v[2],0.0)),qconj(q)); return p[:3]
def compose(a,b): # (t,q)
    return (tuple(x+y for x,y in zip(a[0],qrot(a[1],b[0]))), qmul(a[1],b[1]))
def inv(a):
    qi=qconj(a[1]); t=qrot(qi,a[0]); return (tuple(-x for x in t), qi)
import math, os, random, sys
random.seed(1)
N = int(sys.argv[1]); OUT = sys.argv[2]; os.makedirs(OUT, exist_ok=True); rate = 10.0; d_b = 0.037
def expq(v):
    a=math.sqrt(sum(x*x for x in v))
    if a<1e-12: return (v[0]/2,v[1]/2,v[2]/2,1.0)
    s=math.sin(a/2)/a; return (v[0]*s,v[1]*s,v[2]*s,math.cos(a/2))
def pose(t):
    # smooth legged-like motion: forward, sway, roll/pitch oscillation, yaw wander
    x=1.0*t; y=0.5*math.sin(0.3*t); z=0.05*math.sin(2.1*t)
    r=0.08*math.sin(1.3*t+0.4); p=0.06*math.sin(0.9*t); yw=0.4*math.sin(0.17*t)+0.15*math.sin(0.7*t)
    return ((x,y,z), qmul(qmul(expq((0,0,yw)),expq((0,p,0))),expq((r,0,0))))
X=((-0.5,0.32,0.0),expq((0.01,-0.02,math.pi/2)))
rs,ts=0.0006,0.003
def write(name, f, shift):
    out=open(os.path.join(OUT, f"{name}.tum"), "w"); cov=open(os.path.join(OUT, f"{name}.cov"), "w")
    prev=None
    for k in range(N):
        t=k/rate
        P=f(t)
        noise=((random.gauss(0,ts),random.gauss(0,ts),random.gauss(0,ts)), expq((random.gauss(0,rs),random.gauss(0,rs),random.gauss(0,rs))))
        P=compose(P,noise)
        out.write("%.6f %.9f %.9f %.9f %.12f %.12f %.12f %.12f\n"%((t+shift,)+P[0]+P[1]))
        if k>0:
            c=[0.0]*36
            for i in range(3): c[i*7]=2*ts*ts; c[(i+3)*7]=2*rs*rs
            cov.write("%.6f "%(t+shift)+" ".join("%.6e"%v for v in c)+"\n")
write("a", pose, 0.0)
write("b", lambda t: compose(pose(t), X), d_b)
