#!/usr/bin/env python3
"""More holes from the public cases' truths, for less noisy comparisons than one hole per pattern.

    python3 bench/cut_holes.py OUT_DIR          (then: bench/cases.py --set OUT_DIR)
    python3 bench/cut_holes.py --scans OUT_DIR  (four holes around each scan's public hole)
    python3 bench/cut_holes.py --four OUT_DIR   (four holes per patterned case instead of two)
    python3 bench/cut_holes.py --small OUT_DIR  (two holes per patterned case at 0.6x the radius)
    python3 bench/cut_holes.py --capsule OUT_DIR (two slot-shaped holes per patterned case)

For each patterned synthetic case, cuts two new disk holes of the case's radius from its
complete truth, centred 0.7 and 0.6 radii away from the public hole along the surface's local
axes: faces with a vertex inside the disk are removed and unused vertices dropped (input
vertices keep the truth's order, as in the public cases). Each new case has input.ply, a link
to the truth, and the case's meta.json with the new hole. With --scans, the scans instead get
four new holes each, centred 1.2 radii from the public hole in four directions: one hole per
scan makes the scans' drift (relief vs smooth) a coin toss. With --small, the two holes have
0.6x the public radius (loops of 55-90 edges, about the scans' dragon hole): small holes
against the signature window. With --capsule, the two holes are slots (the case format's
`shape: capsule`): the points within 0.55 radii of a segment 2.2 radii long, at 30° and 120°
to the first local axis: elongated loops, narrower than the signature's reach across.
"""
import sys, json, os
import numpy as np
here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, '..', '..', 'shared', 'eval'))
import meshlib  # noqa: E402
src = os.path.join(here, '..', '..', 'shared', 'data', 'cases')
args = [a for a in sys.argv[1:] if a not in ('--scans', '--four', '--small', '--capsule')]
capsule = '--capsule' in sys.argv[1:]
scale = 0.6 if '--small' in sys.argv[1:] else 1.0
scans = '--scans' in sys.argv[1:]
dst = args[0] if args else sys.exit(__doc__)
cases=['cylinder-ridges','plane-bricks-2holes','plane-bumps-square','plane-noise-band','plane-random-domes','plane-voronoi-cells','sphere-hex-domes']
offsets=[(0.7,-0.6),(-0.6,0.7)]
if '--four' in sys.argv[1:]:
    offsets += [(0.65,0.65),(-0.65,-0.65)]
if scans:
    cases=['scan-bunny-flank','scan-dragon-body','scan-igea-bun']
    offsets=[(1.2,0.0),(0.0,1.2),(-1.2,0.0),(0.0,-1.2)]
for c in cases:
    meta=json.load(open(f'{src}/{c}/meta.json'))
    V,F=meshlib.read_mesh(f'{src}/{c}/truth.ply')[:2]; V=np.asarray(V,float); F=np.asarray(F,int)
    h=meta['holes'][0]; c0=np.array(h['center']); r0=h['radius']; r=r0*scale
    near=np.linalg.norm(V-c0,axis=1)<2*r
    P=V[near]-V[near].mean(0); _,_,vt=np.linalg.svd(P,full_matrices=False)
    for k,(a,b) in enumerate(offsets):
        target=c0+r0*(a*vt[0]+b*vt[1])
        ci=int(np.argmin(np.linalg.norm(V-target,axis=1))); cc=V[ci]
        if capsule:
            ang=np.radians(30+90*k); axis=np.cos(ang)*vt[0]+np.sin(ang)*vt[1]; half=1.1*r0
            t=np.clip((V-cc)@axis,-half,half)
            d=np.linalg.norm(V-(cc+t[:,None]*axis),axis=1); r=0.55*r0
        else:
            d=np.linalg.norm(V-cc,axis=1)
        rm=np.any(d[F]<r,axis=1)
        F2=F[~rm]; used=np.zeros(len(V),bool); used[F2.ravel()]=True
        idx=np.cumsum(used)-1; V2=V[used]; F2=idx[F2]
        loops=meshlib.boundary_loops(F2,len(V2))
        name=f'{c}-v{k}'; out=os.path.join(dst, name); os.makedirs(out,exist_ok=True)
        meshlib.write_ply(f'{out}/input.ply',V2,F2)
        if not os.path.exists(f'{out}/truth.ply'): os.symlink(os.path.abspath(f'{src}/{c}/truth.ply'),f'{out}/truth.ply')
        m=dict(meta); m['name']=name
        m['holes']=[{'center':cc.tolist(),'radius':r,'shape':'disk','n_boundary':None}]
        if capsule:
            m['holes'][0].update(shape='capsule', length=2*half, axis=axis.tolist())
        m['input_vertices']=len(V2); m['input_faces']=len(F2)
        json.dump(m,open(f'{out}/meta.json','w'),indent=1)
        print(name,'loops',len(loops),[len(l) for l in loops], 'removed faces', rm.sum())
