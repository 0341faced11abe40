#!/usr/bin/env python3
"""What a genuine piece of the texture scores: a reference for the pattern gate.

usage: bench/texture_reference.py [--set CASES_DIR] [--ours DIR] [--shifts N] [--cases a,b]

For each case on a plane base (the chart is then the plane itself), the fill vertices of our
output keep their (x, y) and take the height of the *truth* surface at (x, y) + s, for
translations s that carry the hole's disk onto untouched surface (the shifted disk overlaps
no hole of the case): a rigid copy of a real, unbroken piece of the same texture, with none
of the removed content. Two kinds of s:
- `random`: N directions at a distance drawn in [2r, the largest that fits], fixed seed;
- `rim-matched`: the s whose copy agrees best with the known ring around the hole (heights
  within one period of the loop, least squares over a grid of step period/8, over the part
  of the ring that the shift keeps on the surface, at least 80 % of it), what an ideal
  one-patch quilt would choose from an unbounded exemplar.
Each copy is scored with ../shared/eval/score.py (pattern ratio = pattern_score /
pattern_score_truth); the seam is not meaningful (the copy is not blended at the rim).

--ours DIR reads DIR/CASE-relief-fast.ply (bench/cases.py's output); without it the release
CLI fills each case first.
"""
import argparse, atexit, json, os, shutil, subprocess, sys, tempfile
import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, "..", "..", "shared", "eval"))
import meshlib  # noqa: E402
from scipy.interpolate import LinearNDInterpolator  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("--set", default=os.path.join(here, "..", "..", "shared", "data", "cases"))
ap.add_argument("--ours", default="")
ap.add_argument("--shifts", type=int, default=6)
ap.add_argument("--cases", default="")
ap.add_argument("--exe", default=os.path.join(here, "..", "target", "release", "meshmend"))
a = ap.parse_args()
score_py = os.path.join(here, "..", "..", "shared", "eval", "score.py")
tmp = tempfile.mkdtemp(prefix="texref-")
atexit.register(shutil.rmtree, tmp, ignore_errors=True)  # the fills and copies are scratch


def score(case_dir, mesh):
    r = subprocess.run([sys.executable, score_py, case_dir, mesh, "--no-selfint"], capture_output=True, text=True)
    d = json.loads(r.stdout)
    ps, pt = d.get("pattern_score"), d.get("pattern_score_truth")
    return (ps / pt if ps is not None and pt else None), d


names = sorted(n for n in os.listdir(a.set) if os.path.isdir(os.path.join(a.set, n)))
if a.cases:
    names = [n for n in names if n in a.cases.split(",")]
print("case".ljust(28) + "ours".rjust(8) + "random min/median/max".rjust(24) + "rim-matched".rjust(13))
for n in names:
    cd = os.path.join(a.set, n)
    meta = json.load(open(os.path.join(cd, "meta.json")))
    normal = (meta.get("base_param") or {}).get("normal", [0, 0, 1])
    if meta.get("base") != "plane" or not meta.get("period") or list(map(float, normal)) != [0.0, 0.0, 1.0]:
        continue  # heights are read along z: only z-up planes
    ours = os.path.join(a.ours, f"{n}-relief-fast.ply") if a.ours else os.path.join(tmp, f"{n}.ply")
    if not a.ours:
        pf = os.path.join(tmp, f"{n}.json")
        json.dump({"mode": "relief", "holes": {"near": [h["center"] for h in meta["holes"]]}}, open(pf, "w"))
        subprocess.run([a.exe, "fill", os.path.join(cd, "input.ply"), "-o", ours, "--params", pf, "-q"],
                       check=True, capture_output=True)
    VI = np.asarray(meshlib.read_mesh(os.path.join(cd, "input.ply"))[0], float)
    VT = np.asarray(meshlib.read_mesh(os.path.join(cd, "truth.ply"))[0], float)
    V, F = meshlib.read_mesh(ours)[:2]
    V, F = np.array(V, float), np.asarray(F, int)
    base = len(VI)  # the CLI appends the fill's vertices after the input's
    truth_z = LinearNDInterpolator(VT[:, :2], VT[:, 2])
    per = float(meta["period"])
    holes = [(np.array(h["center"][:2], float), float(h["radius"])) for h in meta["holes"]]
    lo, hi = VT[:, :2].min(0), VT[:, :2].max(0)
    fill_xy = V[base:, :2]
    owner = np.argmin(np.stack([np.linalg.norm(fill_xy - c, axis=1) for c, _ in holes], axis=1), axis=1)
    rng = np.random.default_rng(7)

    def valid(k, s, pad):
        c, r = holes[k]
        cs = c + s
        inside = np.all(cs - r - pad >= lo) and np.all(cs + r + pad <= hi)
        return inside and all(np.linalg.norm(cs - c2) >= r + r2 for c2, r2 in holes)

    def copy(shifts):
        W = V.copy()
        for k, s in enumerate(shifts):
            sel = np.nonzero(owner == k)[0]
            W[base + sel, 2] = truth_z(fill_xy[sel] + s)
        if np.isnan(W[:, 2]).any():
            return None
        out = os.path.join(tmp, f"{n}-copy.ply")
        meshlib.write_ply(out, W, F)
        return score(cd, out)[0]

    r_ours = score(cd, ours)[0]
    randoms = []
    for _ in range(a.shifts):
        shifts = []
        for k, (c, r) in enumerate(holes):
            for _try in range(200):
                ang = rng.uniform(0, 2 * np.pi)
                dist = rng.uniform(2 * r, 0.5 * np.linalg.norm(hi - lo))
                s = dist * np.array([np.cos(ang), np.sin(ang)])
                if valid(k, s, 0.0):
                    shifts.append(s)
                    break
        if len(shifts) == len(holes):
            x = copy(shifts)
            if x is not None:
                randoms.append(x)
    best = []
    for k, (c, r) in enumerate(holes):
        d = np.linalg.norm(VI[:, :2] - c, axis=1)
        ring = VI[(d > r) & (d < r + per)]
        step = per / 8
        cand = [np.array([x, y]) for x in np.arange(lo[0] - c[0], hi[0] - c[0], step)
                for y in np.arange(lo[1] - c[1], hi[1] - c[1], step)]
        cand = [s for s in cand if valid(k, s, 0.0)]

        def ring_error(s):
            e = truth_z(ring[:, :2] + s) - ring[:, 2]
            ok = np.isfinite(e)
            # a ring that runs off the surface is compared where it lies on it (most of it)
            return float(np.mean(e[ok] ** 2)) if ok.mean() >= 0.8 else np.inf
        errs = [ring_error(s) for s in cand]
        best.append(cand[int(np.argmin(errs))] if cand and np.isfinite(min(errs)) else None)
    r_rim = copy(best) if all(b is not None for b in best) else None
    f = lambda x: "-" if x is None else f"{x:.3f}"  # noqa: E731
    rs = sorted(randoms)
    rnd = f"{f(rs[0])}/{f(rs[len(rs) // 2])}/{f(rs[-1])}" if rs else "-"
    print(n[:27].ljust(28) + f(r_ours).rjust(8) + rnd.rjust(24) + f(r_rim).rjust(13), flush=True)
