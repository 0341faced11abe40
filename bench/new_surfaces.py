#!/usr/bin/env python3
"""Cases on bases and patterns that the public set does not have, for a generality check.

    python3 bench/new_surfaces.py OUT_DIR      (then: bench/cases.py --set OUT_DIR)

The case format is the public one (../shared/data/cases/README.md): truth.ply, input.ply (the
truth with the faces that touch a disk removed and unused vertices dropped, input vertices in
the truth's order), meta.json (base, base_param, pattern, period, holes). The truth is a
near-equilateral lattice of unit edge in the base's pattern coordinates, displaced along the
base normal: `truth vertex = base(pu, pv) + h(pu, pv) * n(pu, pv)`. Bases: a torus seen from
outside (positive Gaussian curvature), the same torus's inner side (negative), and a saddle
z = a (x^2 - y^2). Patterns: hexagonal domes, ridges at 35 degrees, an egg-crate, and a dimpled
plate (round pits on a hexagonal lattice). The scorer (../shared/eval/score.py) reads the base
from base_param; the hole is one disk of radius 20 at the patch centre.
"""
import json, os, sys
import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, '..', '..', 'shared', 'eval'))
import meshlib  # noqa: E402

SIZE, RADIUS, AMP = 110.0, 20.0, 1.4


def lattice(size):
    """Triangular lattice of unit edge over [-size/2, size/2]^2: points and faces."""
    dy = np.sqrt(3) / 2
    nx, ny = int(size) + 1, int(size / dy) + 1
    P, F = [], []
    for j in range(ny):
        for i in range(nx):
            P.append((-size / 2 + i + 0.5 * (j % 2), -size / 2 + j * dy))
    idx = lambda i, j: j * nx + i  # noqa: E731
    for j in range(ny - 1):
        for i in range(nx - 1):
            a, b, c, d = idx(i, j), idx(i + 1, j), idx(i, j + 1), idx(i + 1, j + 1)
            if j % 2 == 0:
                F += [(a, b, c), (b, d, c)]
            else:
                F += [(a, d, c), (a, b, d)]
    return np.array(P), np.array(F, dtype=np.int64)


def hex_centres(period, extent):
    c = []
    for j in range(-int(extent / period) - 2, int(extent / period) + 3):
        for i in range(-int(extent / period) - 2, int(extent / period) + 3):
            c.append(((i + 0.5 * (j % 2)) * period, j * period * np.sqrt(3) / 2))
    return np.array(c)


def nearest_distance(Q, C):
    from scipy.spatial import cKDTree
    return cKDTree(C).query(Q)[0]


def pattern(kind, Q, period):
    pu, pv = Q[:, 0], Q[:, 1]
    if kind == 'hex-domes':
        d = nearest_distance(Q, hex_centres(period, np.abs(Q).max()))
        r = 0.4 * period
        return AMP * np.where(d < r, 0.5 * (1 + np.cos(np.pi * d / r)), 0.0)
    if kind == 'ridges-35':
        a = np.radians(35)
        s = (pu * np.cos(a) + pv * np.sin(a)) / period
        return AMP * np.maximum(0.0, np.cos(2 * np.pi * s)) ** 2
    if kind == 'egg-crate':
        return 0.5 * AMP * (1 + np.sin(2 * np.pi * pu / period) * np.sin(2 * np.pi * pv / period))
    if kind == 'dimples':
        d = nearest_distance(Q, hex_centres(period, np.abs(Q).max()))
        r = 0.35 * period
        return -AMP * np.where(d < r, np.sqrt(np.maximum(0.0, 1 - (d / r) ** 2)), 0.0)
    raise ValueError(kind)


def cut_disk(V, F, d, radius):
    """The input of a case: faces touching the disk d < radius removed, unused vertices dropped
    (input vertices keep the truth's order). Returns (vertices, faces)."""
    F2 = F[~np.any(d[F] < radius, axis=1)]
    used = np.zeros(len(V), bool)
    used[F2.ravel()] = True
    return V[used], (np.cumsum(used) - 1)[F2]


def write_case(out, V, F, ci, d, fields):
    """Writes the case folder `out`: truth.ply (V, F), input.ply (the faces touching the disk
    d < RADIUS around vertex ci removed) and meta.json (`fields` plus the outer boundary, the
    mean edge and the hole); prints the input's loop lengths."""
    VI, FI = cut_disk(V, F, d, RADIUS)
    os.makedirs(out, exist_ok=True)
    meshlib.write_ply(f'{out}/truth.ply', V, F)
    meshlib.write_ply(f'{out}/input.ply', VI, FI)
    e = np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1).mean()
    meta = dict(fields, outer_boundary=True, mean_edge=float(e),
                holes=[{'center': V[ci].tolist(), 'radius': RADIUS, 'shape': 'disk'}])
    json.dump(meta, open(f'{out}/meta.json', 'w'), indent=1)
    loops = meshlib.boundary_loops(FI, len(VI))
    print(os.path.basename(out), 'vertices', len(V), 'loops', [len(l) for l in loops], 'removed faces', len(F) - len(FI))


def torus(Q, R, r, phi0):
    """Pattern coordinates (pu, pv) = ((R + r cos phi0) theta, r (phi - phi0)) to points, normals."""
    th = Q[:, 0] / (R + r * np.cos(phi0))
    ph = phi0 + Q[:, 1] / r
    radial = np.stack([np.cos(th), np.sin(th), 0 * th], 1)
    n = np.cos(ph)[:, None] * radial + np.sin(ph)[:, None] * np.array([0, 0, 1.0])
    return R * radial + r * n, n


def saddle(Q, a):
    x, y = Q[:, 0], Q[:, 1]
    P = np.stack([x, y, a * (x * x - y * y)], 1)
    n = np.stack([-2 * a * x, 2 * a * y, np.ones_like(x)], 1)
    return P, n / np.linalg.norm(n, axis=1, keepdims=True)


def out_dir_arg(doc):
    """The output folder, a case script's one argument; anything else (none, two, an option
    such as --help) prints the script's usage and exits instead of writing cases there."""
    if len(sys.argv) != 2 or sys.argv[1].startswith('-'):
        sys.exit(doc)
    return sys.argv[1]


if __name__ == '__main__':
    dst = out_dir_arg(__doc__)
    cases = [
        ('torus-outer-hex-domes', 'torus', 'hex-domes', 10.0),
        ('torus-inner-ridges', 'torus-inner', 'ridges-35', 12.0),
        ('saddle-egg-crate', 'saddle', 'egg-crate', 10.0),
        ('saddle-dimples', 'saddle', 'dimples', 10.0),
    ]
    Q, F0 = lattice(SIZE)
    for name, base, kind, period in cases:
        if base.startswith('torus'):
            R, r = 70.0, 30.0
            phi0 = 0.0 if base == 'torus' else 2.6
            P, n = torus(Q, R, r, phi0)
            meta_base = {'base': 'torus', 'base_param': {'center': [0, 0, 0], 'axis': [0, 0, 1], 'major_radius': R,
                                                         'minor_radius': r, 'phi0': phi0}}
        else:
            a = 0.004
            P, n = saddle(Q, a)
            meta_base = {'base': 'saddle', 'base_param': {'origin': [0, 0, 0], 'a': a, 'normal': [0, 0, 1]}}
        V = P + pattern(kind, Q, period)[:, None] * n
        # the faces wind around n (the lattice's own winding may face the other way on a base)
        f0 = F0[len(F0) // 2]
        F = F0 if np.cross(P[f0[1]] - P[f0[0]], P[f0[2]] - P[f0[0]]) @ n[f0[0]] > 0 else F0[:, ::-1].copy()
        ci = int(np.argmin(np.linalg.norm(Q, axis=1)))
        write_case(os.path.join(dst, name), V, F, ci, np.linalg.norm(V - V[ci], axis=1),
                   dict(name=name, pattern='near-regular', pattern_kind=kind, period=period, amplitude=AMP,
                        generator='bench/new_surfaces.py', **meta_base))
