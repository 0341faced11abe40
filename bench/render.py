#!/usr/bin/env python3
"""Render filled meshes around a case's hole as height maps (relief along the base normal).

usage: bench/render.py [--shade] [--hole K] CASE_DIR OUT.png MESH.ply [MESH.ply ...]
(truth is drawn first; --hole picks the case's K-th hole in meta.json, default 0)

--shade draws the surface lit from the upper left (per-vertex normals) instead of heights: fine
relief and seams show there, while a height map shows mostly the shape.
"""
import json, os, sys
import numpy as np
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "shared", "eval"))
import meshlib  # noqa: E402

args = sys.argv[1:]
shade = "--shade" in args
args = [a for a in args if a != "--shade"]
hole = 0
if "--hole" in args:
    k = args.index("--hole")
    hole = int(args[k + 1])
    del args[k:k + 2]
case, out, meshes = args[0], args[1], args[2:]
meta = json.load(open(os.path.join(case, "meta.json")))
h = meta["holes"][hole]
c = np.array(h["center"])
rad = h["radius"] * 1.8
paths = [os.path.join(case, "truth.ply")] + meshes
fig, axes = plt.subplots(1, len(paths), figsize=(5 * len(paths), 5))
frame = None
for ax, p in zip(np.atleast_1d(axes), paths):
    V, F = meshlib.read_mesh(p)[:2]
    V = np.asarray(V, float); F = np.asarray(F, int)
    d = np.linalg.norm(V - c, axis=1)
    near = d < rad
    if frame is None:
        # one local frame for every panel, from the truth near the hole (principal axes; the
        # normal is the least one): a frame per mesh turned each panel by its own in-plane
        # axes, and the colour range is the truth's so heights compare across panels
        P = V[near] - c
        vt = np.linalg.svd(P - P.mean(0), full_matrices=False)[2]
        frame = (vt[0], vt[1], vt[2])
        z = (V[near] - c) @ vt[2]
        zlim = (np.percentile(z, 1), np.percentile(z, 99))
    e1, e2, n = frame
    X, Y, Z = (V - c) @ e1, (V - c) @ e2, (V - c) @ n
    keep = np.all(near[F], axis=1)
    if shade:
        L = np.stack([X, Y, Z], axis=1)
        fn = np.cross(L[F[:, 1]] - L[F[:, 0]], L[F[:, 2]] - L[F[:, 0]])
        vn = np.zeros_like(L)
        for k in range(3):
            np.add.at(vn, F[:, k], fn)
        vn /= np.linalg.norm(vn, axis=1)[:, None] + 1e-300
        vn *= np.sign(vn[near, 2].mean())  # normals toward the viewer
        light = np.array([-1.0, 1.0, 1.5]) / np.linalg.norm([-1.0, 1.0, 1.5])
        ax.tripcolor(X, Y, F[keep], vn @ light, shading="gouraud", cmap="gray", vmin=0.0, vmax=1.0)
    else:
        ax.tripcolor(X, Y, F[keep], Z, shading="gouraud", cmap="viridis", vmin=zlim[0], vmax=zlim[1])
    ax.set_xlim(-rad, rad); ax.set_ylim(-rad, rad)
    ax.set_aspect("equal"); ax.set_title(os.path.basename(p)); ax.axis("off")
plt.tight_layout(); plt.savefig(out, dpi=70)
