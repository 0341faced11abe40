#!/usr/bin/env python3
"""More holes from the public cases' truths, for less noisy comparisons than one hole per pattern.

    python3 bench/cut_holes.py OUT_DIR        (then: bench/cases.py --set OUT_DIR)

For each patterned synthetic case, cuts two new disk holes of the case's radius from its
complete truth, centred 0.7 and 0.6 radii away from the public hole along the surface's local
axes: faces with a vertex inside the disk are removed and unused vertices dropped (input
vertices keep the truth's order, as in the public cases). Each new case has input.ply, a link
to the truth, and the case's meta.json with the new hole.
"""
import sys, json, os
import numpy as np
here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, '..', '..', 'shared', 'eval'))
import meshlib  # noqa: E402
src = os.path.join(here, '..', '..', 'shared', 'data', 'cases')
dst = sys.argv[1] if len(sys.argv) > 1 else sys.exit(__doc__)
cases=['cylinder-ridges','plane-bricks-2holes','plane-bumps-square','plane-noise-band','plane-random-domes','plane-voronoi-cells','sphere-hex-domes']
for c in cases:
    meta=json.load(open(f'{src}/{c}/meta.json'))
    V,F=meshlib.read_mesh(f'{src}/{c}/truth.ply')[:2]; V=np.asarray(V,float); F=np.asarray(F,int)
    h=meta['holes'][0]; c0=np.array(h['center']); r=h['radius']
    near=np.linalg.norm(V-c0,axis=1)<2*r
    P=V[near]-V[near].mean(0); _,_,vt=np.linalg.svd(P,full_matrices=False)
    for k,(a,b) in enumerate([(0.7,-0.6),(-0.6,0.7)]):
        target=c0+r*(a*vt[0]+b*vt[1])
        ci=int(np.argmin(np.linalg.norm(V-target,axis=1))); cc=V[ci]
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
        m['input_vertices']=len(V2); m['input_faces']=len(F2)
        json.dump(m,open(f'{out}/meta.json','w'),indent=1)
        print(name,'loops',len(loops),[len(l) for l in loops], 'removed faces', rm.sum())
