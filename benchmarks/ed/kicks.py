"""Poisson pair kicks against fixed-interval kicks of every disc: steady T_tr and R (phi = 0.34, N = 2000).

r_n = 0.9, r_t^m = 0.4, mu = 0.5, xi0 = 1; fixed interval 0.1 mean free times (calendar rebuilt per kick);
Poisson pair kicks at 0.25, 1 and 4 kicks per disc per mean free time. Writes benchmarks/ed/kicks.json.

    PYTHONPATH=src python benchmarks/ed/kicks.py 2000 300
"""
import sys, math, json, os, numpy as np
from pathlib import Path
sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tests"))
from test_ed import _gas, _advance, _enskog, _steady
N=int(sys.argv[1]); duration=float(sys.argv[2])
ts=np.arange(1,int(duration/0.1)+1)*0.1
mft=1.0/_enskog(0.34,1.4)
rows=[]
for mode,kappa in [(1,0.1),(0,4.0),(0,1.0),(0,0.25)]:
    box,pos,vel,w=_gas(N,0.34,seed=11); _advance(pos,vel,w,[5.0],box)
    kw=dict(r_n=0.9,rtm=0.4,mu=0.5,xi0=1.0,tc=0.0,seed=5)
    if mode==0: kw.update(kick_rate=kappa*N/(2*mft), next_kick=0.0)
    else: kw.update(kick_mode=1,kick_dt=kappa*mft,next_kick=kappa*mft)
    out,c,_=_advance(pos,vel,w,ts,box,**kw)
    t,r=_steady(ts,out["T_tr"],out["T_rot"])
    row=dict(scheme="fixed interval" if mode else "poisson pairs", kicks_per_mft=1/kappa if mode else kappa,T_tr=t.mean,T_tr_err=t.err,R=r.mean,R_err=r.err,collisions=int(c["collisions"]),kicks=int(c["kicks"]))
    rows.append(row); print(json.dumps(row),flush=True)
Path(__file__).with_name("kicks.json").write_text(json.dumps(dict(N=N,duration=duration,phi=0.34,r_n=0.9,rtm=0.4,mu=0.5,window="last 60%",load1=os.getloadavg()[0],rows=rows),indent=1))
