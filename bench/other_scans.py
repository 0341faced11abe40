#!/usr/bin/env python3
"""Holes in the scans that no public case is cut from, for a generality check on real relief.

    python3 bench/other_scans.py OUT_DIR   (then: bench/cases.py --set OUT_DIR)

The public scan cases are cut from three of the six scans in ../shared/data/scans (bunny,
dragon, igea). This cuts four holes in each of the other three: armadillo, horse (whose faces
are inside out in the source) and nefertiti (an irregular triangulation with flat cut faces),
and two more at new places in each public scan. A hole is a geodesic disk (Dijkstra on edge
lengths) of 8, 10, 13 or 18 mean edges around a vertex drawn with a fixed seed, as the public
scan cases are (their `radius_edges` are 8, 13 and 18). A draw is rejected when the disk
would not leave one new simple loop (the removed faces must form a topological disk), when it
comes within four radii of a boundary the scan already has, or within three radii of an earlier
hole's centre on the same scan. The case format is the public one: input.ply keeps the truth's
vertex order, truth.ply links to a cleaned copy of the scan (unreferenced vertices dropped,
as the public cases do), meta.json says `base: scan`.
"""
import json, os, sys
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

here = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, here)
sys.path.insert(0, os.path.join(here, '..', '..', 'shared', 'eval'))
import meshlib  # noqa: E402
from new_surfaces import out_dir_arg  # noqa: E402

SCANS = os.path.join(here, '..', '..', 'shared', 'data', 'scans')
PLAN = [('armadillo', 4), ('horse', 4), ('nefertiti', 4), ('bunny', 2), ('dragon', 2), ('igea', 2)]
RADII = [8.0, 13.0, 18.0, 10.0]


def clean(V, F):
    used = np.zeros(len(V), bool)
    used[F.ravel()] = True
    idx = np.cumsum(used) - 1
    return V[used], idx[F]


def edge_graph(V, F):
    E = np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    E = np.unique(np.sort(E, axis=1), axis=0)
    w = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    n = len(V)
    G = coo_matrix((np.r_[w, w], (np.r_[E[:, 0], E[:, 1]], np.r_[E[:, 1], E[:, 0]])), shape=(n, n)).tocsr()
    return G, float(w.mean()), len(E)


def is_disk(F):
    """Whether a face set is a topological disk: V - E + F = 1 and one simple boundary loop
    (every boundary vertex on exactly two boundary edges; two disks sharing a vertex, a
    bowtie, also have V - E + F = 1)."""
    if len(F) == 0:
        return False
    E_all = np.sort(np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    E, count = np.unique(E_all, axis=0, return_counts=True)
    if len(np.unique(F)) - len(E) + len(F) != 1:
        return False
    _, per_vertex = np.unique(E[count == 1].ravel(), return_counts=True)
    return bool(np.all(per_vertex == 2))


def main():
    dst = out_dir_arg(__doc__)
    template = json.load(open(os.path.join(here, '..', '..', 'shared', 'data', 'cases', 'scan-bunny-flank', 'meta.json')))
    for si, (scan, count) in enumerate(PLAN):
        V, F = meshlib.read_mesh(os.path.join(SCANS, scan + '.ply'))[:2]
        V = np.asarray(V, float)
        F = np.asarray(F, np.int64)
        V, F = clean(V, F)
        G, E_mean, _ = edge_graph(V, F)
        loops0 = meshlib.boundary_loops(F, len(V))
        bnd = np.array(sorted({v for L in loops0 for v in L}), np.int64)
        truth = os.path.join(dst, f'_truth-{scan}.ply')
        os.makedirs(dst, exist_ok=True)
        meshlib.write_ply(truth, V, F)
        rng = np.random.default_rng(300 + si)
        centres = []
        tries = 0
        while len(centres) < count and tries < 400:
            tries += 1
            ci = int(rng.integers(len(V)))
            r = RADII[len(centres) % len(RADII)] * E_mean
            if any(np.linalg.norm(V[ci] - V[c]) < 3 * r for c, _ in centres):
                continue
            if len(bnd) and np.linalg.norm(V[bnd] - V[ci], axis=1).min() < 4 * r:
                continue
            d = dijkstra(G, indices=ci, limit=1.5 * r)
            gone = d < r
            rm = np.any(gone[F], axis=1)
            if not is_disk(F[rm]):
                continue
            F2 = F[~rm]
            used = np.zeros(len(V), bool)
            used[F2.ravel()] = True
            idx = np.cumsum(used) - 1
            V2, F2 = V[used], idx[F2]
            loops = meshlib.boundary_loops(F2, len(V2))
            if len(loops) != len(loops0) + 1:
                continue
            orig = np.nonzero(used)[0]
            bset = set(bnd.tolist())
            n_b = [len(L) for L in loops if int(orig[L[0]]) not in bset][0]
            centres.append((ci, r))
            k = len(centres) - 1
            name = f'scan-{scan}-h{k}'
            out = os.path.join(dst, name)
            os.makedirs(out, exist_ok=True)
            meshlib.write_ply(f'{out}/input.ply', V2, F2)
            link = f'{out}/truth.ply'
            if not os.path.lexists(link):
                os.symlink(os.path.abspath(truth), link)
            m = json.loads(json.dumps(template))
            m.update(name=name, seed=300 + si, mean_edge=E_mean, truth_vertices=len(V), truth_faces=len(F),
                     input_vertices=len(V2), input_faces=len(F2), outer_boundary=bool(loops0))
            m['base_param'] = {'source': f'shared/data/scans/{scan}.ply', 'truth_is': 'the cleaned source mesh'}
            m['outer_boundary_note'] = (f'truth has {len(loops0)} pre-existing boundary loop(s)' if loops0
                                        else 'truth is closed; only the listed holes are open')
            m['holes'] = [{'center': V[ci].tolist(), 'radius': r, 'shape': 'disk', 'radius_edges': r / E_mean,
                           'distance': 'geodesic (Dijkstra on edge lengths)', 'n_boundary': n_b,
                           'n_removed_faces': int(rm.sum())}]
            m.pop('spec', None)
            json.dump(m, open(f'{out}/meta.json', 'w'), indent=1)
            print(name, 'radius', round(r / E_mean, 1), 'edges, loop', n_b, 'removed faces', int(rm.sum()))
        if len(centres) < count:
            print(scan, f'only {len(centres)} holes after {tries} draws')


if __name__ == '__main__':
    main()
