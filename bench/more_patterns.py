#!/usr/bin/env python3
"""Plane cases with reliefs that no other set has, for a generality check.

    python3 bench/more_patterns.py OUT_DIR      (then: bench/cases.py --set OUT_DIR)

Same lattice, hole and case format as bench/new_surfaces.py (a 110 x 110 patch of unit edge,
one disk of radius 20 at the centre, displaced along +z), on a plane so that the pattern alone
differs from the public cases:
  - wood-grain: anisotropic and random: stripes 6 edges apart whose phase wanders with a few
    long random waves (stochastic: no two stripes alike, the texture runs in one direction);
  - knurl: a diamond knurl, two families of V-grooves at +-40 degrees (sharp creases, period 8);
  - two-scale: domes 24 edges apart carrying bumps 6 edges apart (relief at two scales, the
    larger about two signature windows);
  - pits: random round pits of random size and depth on a flat plate (sparse, stochastic).
Seeds are fixed, so the cases are the same on every run.
"""
import os, sys
import numpy as np

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, here)
sys.path.insert(0, os.path.join(here, '..', '..', 'shared', 'eval'))
from new_surfaces import SIZE, lattice, hex_centres, nearest_distance, out_dir_arg, write_case  # noqa: E402

AMP = 1.4


def pattern(kind, Q, rng):
    x, y = Q[:, 0], Q[:, 1]
    if kind == 'wood-grain':
        warp = np.zeros(len(Q))
        for _ in range(6):
            k = rng.uniform(2 * np.pi / 60, 2 * np.pi / 25)
            a = rng.uniform(0, 2 * np.pi)
            d = np.array([np.cos(a), np.sin(a)])
            warp += rng.uniform(0.5, 1.5) * np.sin(k * (Q @ d) + rng.uniform(0, 2 * np.pi))
        s = (y + 2.0 * warp) / 6.0
        return AMP * 0.5 * (1 + np.sin(2 * np.pi * s)) ** 1.5 / 2 ** 0.5
    if kind == 'knurl':
        h = []
        for a in (np.radians(40), np.radians(-40)):
            s = (x * np.cos(a) + y * np.sin(a)) / 8.0
            h.append(np.abs(s - np.round(s)) * 2)  # triangle wave in [0, 1], V-grooves at 0
        return AMP * np.minimum(h[0], h[1])
    if kind == 'two-scale':
        big = nearest_distance(Q, hex_centres(24.0, np.abs(Q).max()))
        r = 0.45 * 24.0
        dome = np.where(big < r, 0.5 * (1 + np.cos(np.pi * big / r)), 0.0)
        small = nearest_distance(Q, hex_centres(6.0, np.abs(Q).max()) + [1.3, 0.7])
        rs = 0.4 * 6.0
        bump = np.where(small < rs, 0.5 * (1 + np.cos(np.pi * small / rs)), 0.0)
        return AMP * (1.5 * dome + 0.5 * bump)
    if kind == 'pits':
        n = int(SIZE * SIZE / 150)
        C = rng.uniform(-SIZE / 2 - 5, SIZE / 2 + 5, (n, 2))
        R = rng.uniform(2.0, 5.0, n)
        D = rng.uniform(0.6, 1.4, n)
        from scipy.spatial import cKDTree
        h = np.zeros(len(Q))
        tree = cKDTree(Q)
        for c, r, dep in zip(C, R, D):
            idx = tree.query_ball_point(c, r)
            d = np.linalg.norm(Q[idx] - c, axis=1)
            h[idx] = np.minimum(h[idx], -AMP * dep * np.sqrt(np.maximum(0.0, 1 - (d / r) ** 2)))
        return h
    raise ValueError(kind)


if __name__ == '__main__':
    dst = out_dir_arg(__doc__)
    cases = [
        ('plane-wood-grain', 'wood-grain', 'stochastic', 6.0),
        ('plane-knurl', 'knurl', 'near-regular', 8.0 / np.sin(np.radians(80))),
        ('plane-two-scale', 'two-scale', 'near-regular', 24.0),
        ('plane-pits', 'pits', 'stochastic', 10.0),
    ]
    Q, F = lattice(SIZE)
    for seed, (name, kind, kind_class, period) in enumerate(cases):
        rng = np.random.default_rng(500 + seed)
        V = np.column_stack([Q, pattern(kind, Q, rng)])
        if np.cross(V[F[0, 1]] - V[F[0, 0]], V[F[0, 2]] - V[F[0, 0]])[2] < 0:
            F = F[:, ::-1].copy()
        ci = int(np.argmin(np.linalg.norm(Q, axis=1)))
        write_case(os.path.join(dst, name), V, F, ci, np.linalg.norm(Q - Q[ci], axis=1),
                   dict(name=name, base='plane', pattern=kind_class, pattern_kind=kind, period=float(period),
                        amplitude=AMP, generator='bench/more_patterns.py',
                        base_param={'origin': [0, 0, 0], 'normal': [0, 0, 1], 'u_axis': [1, 0, 0],
                                    'v_axis': [0, 1, 0], 'pattern_coords': 'pu = x, pv = y'}))
