#!/usr/bin/env python3
"""Patterns at other scales than the public cases', for a generality check.

    python3 bench/scales.py OUT_DIR                (then: bench/cases.py --set OUT_DIR)
    python3 bench/scales.py --subdivide OUT_DIR    the public patterned cases, twice as fine

Every public patterned case has a period of 10-12 mean edges, about one signature window.
These cases keep the shapes and change the period in edges: a plane lattice of unit edge
(bench/new_surfaces.py's), displaced by a pattern of period 6, 9, 12, 18 or 24, with one disk
hole of radius 1.7 periods at the centre (at least 12 edges) and a sheet 9 periods wide (at
least 110 edges). Patterns: hexagonal domes, ridges at 35 degrees, an egg-crate, and smooth
band-limited noise (random phases, wavelengths 0.7-1.4 periods; seeded). The case format is the
public one; the scorer reads the plane from base_param.

With --subdivide, each public patterned truth is split 1-to-4 at its edge midpoints (the same
relief, piecewise linear, at twice the period in edges) and its holes are cut again from the
finer truth (every face touching a hole's disk removed); meta.json is the public one with the
new mean edge.
"""
import json, os, sys
import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(here, '..', '..', 'shared', 'eval'))
sys.path.insert(0, here)
import meshlib  # noqa: E402
from new_surfaces import cut_disk, lattice, out_dir_arg, pattern  # noqa: E402

AMP = 1.4


def band_noise(Q, period, seed):
    """Sum of 48 plane waves, wavelengths uniform in [0.7, 1.4] periods, random directions and phases."""
    rng = np.random.default_rng(seed)
    h = np.zeros(len(Q))
    for _ in range(48):
        lam = period * rng.uniform(0.7, 1.4)
        a = rng.uniform(0, np.pi)
        k = 2 * np.pi / lam * np.array([np.cos(a), np.sin(a)])
        h += np.cos(Q @ k + rng.uniform(0, 2 * np.pi))
    return AMP * h / (2.5 * np.sqrt(48 / 2))


def subdivide(V, F):
    """1-to-4 midpoint split; the truth's vertices keep their indices, midpoints follow."""
    E = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    keys, inv = np.unique(E[:, 0] * len(V) + E[:, 1], return_inverse=True)
    a, b = keys // len(V), keys % len(V)
    V2 = np.vstack([V, 0.5 * (V[a] + V[b])])
    m = len(V) + inv.reshape(3, -1).T  # midpoints of edges (0,1), (1,2), (2,0) per face
    F2 = np.concatenate([np.column_stack([F[:, 0], m[:, 0], m[:, 2]]), np.column_stack([F[:, 1], m[:, 1], m[:, 0]]),
                         np.column_stack([F[:, 2], m[:, 2], m[:, 1]]), m])
    return V2, F2


def subdivided_public(dst):
    cases = os.path.join(here, '..', '..', 'shared', 'data', 'cases')
    for name in sorted(d for d in os.listdir(cases) if os.path.isdir(os.path.join(cases, d))):
        meta = json.load(open(os.path.join(cases, name, 'meta.json')))
        if meta.get('pattern') in (None, 'scan', 'smooth'):
            continue
        V, F = meshlib.read_mesh(os.path.join(cases, name, 'truth.ply'))[:2]
        V, F = subdivide(np.asarray(V, float), np.asarray(F, np.int64))
        keep = np.ones(len(F), bool)
        for h in meta['holes']:
            d = np.linalg.norm(V - np.array(h['center']), axis=1)
            keep &= ~np.any(d[F] < h['radius'], axis=1)
        VI, FI = cut_disk(V, F[keep], np.full(len(V), np.inf), 0.0)
        out = os.path.join(dst, name + '-fine')
        os.makedirs(out, exist_ok=True)
        meshlib.write_ply(f'{out}/truth.ply', V, F)
        meshlib.write_ply(f'{out}/input.ply', VI, FI)
        meta.update(name=name + '-fine', mean_edge=float(meshlib.mean_edge_length(V, F)),
                    generator='bench/scales.py --subdivide')
        json.dump(meta, open(f'{out}/meta.json', 'w'), indent=1)
        print(name + '-fine', 'vertices', len(V), 'loops', [len(l) for l in meshlib.boundary_loops(FI, len(VI))])


if __name__ == '__main__':
    if len(sys.argv) > 2 and sys.argv[1] == '--subdivide':
        subdivided_public(sys.argv[2])
        sys.exit()
    dst = out_dir_arg(__doc__)
    kinds = ['hex-domes', 'ridges-35', 'egg-crate', 'noise']
    for period in [6.0, 9.0, 12.0, 18.0, 24.0]:
        size = max(110.0, 9 * period)
        radius = max(12.0, 1.7 * period)
        Q, F = lattice(size)
        for kind in kinds:
            h = band_noise(Q, period, int(period)) if kind == 'noise' else pattern(kind, Q, period)
            V = np.column_stack([Q, h])
            ci = int(np.argmin(np.linalg.norm(Q, axis=1)))
            d = np.linalg.norm(Q - Q[ci], axis=1)
            VI, FI = cut_disk(V, F, d, radius)
            name = f'{kind}-p{int(period)}'
            out = os.path.join(dst, name)
            os.makedirs(out, exist_ok=True)
            meshlib.write_ply(f'{out}/truth.ply', V, F)
            meshlib.write_ply(f'{out}/input.ply', VI, FI)
            e = np.linalg.norm(V[F[:, 0]] - V[F[:, 1]], axis=1).mean()
            meta = dict(name=name, base='plane',
                        base_param={'origin': [0, 0, 0], 'normal': [0, 0, 1], 'u_axis': [1, 0, 0],
                                    'v_axis': [0, 1, 0], 'size': [size, size], 'pattern_coords': 'pu = x, pv = y'},
                        pattern='stochastic' if kind == 'noise' else 'near-regular', pattern_kind=kind,
                        period=period, amplitude=AMP, outer_boundary=True, mean_edge=float(e),
                        generator='bench/scales.py',
                        holes=[{'center': V[ci].tolist(), 'radius': radius, 'shape': 'disk'}])
            json.dump(meta, open(f'{out}/meta.json', 'w'), indent=1)
            loops = meshlib.boundary_loops(FI, len(VI))
            print(name, 'vertices', len(V), 'loops', [len(l) for l in loops])
