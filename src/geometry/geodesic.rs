//! Approximate geodesic distances: multi-source Dijkstra over edge lengths (DESIGN §2.2, the
//! offset region).

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use crate::mesh::Vec3;
use crate::mesh::topology::{NONE, Topology};

/// Heap entry ordered so that `BinaryHeap` pops the smallest distance first, ties broken by the
/// smaller vertex index (deterministic settle order).
#[derive(Clone, Copy, PartialEq)]
struct Entry {
    dist: f64,
    vertex: u32,
}
impl Eq for Entry {}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> Ordering {
        other.dist.total_cmp(&self.dist).then_with(|| other.vertex.cmp(&self.vertex))
    }
}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}

/// Multi-source Dijkstra over the mesh edges with Euclidean edge lengths (DESIGN §2.2).
///
/// Returns, per vertex, the shortest edge-path distance to the nearest of `sources` (0 at the
/// sources), or `f64::INFINITY` when that distance exceeds `max_distance` or the vertex is not
/// connected to a source. Every vertex with a distance `≤ max_distance` gets its exact
/// graph distance (paths never need to leave the ball). Use `f64::INFINITY` for no limit.
///
/// Deterministic: ties are broken by vertex index. Sources out of range are ignored; edges with
/// non-finite lengths are not traversed. O((V + E) log V) over the vertices reached only (plus
/// the O(V) distance vector).
pub fn dijkstra(positions: &[Vec3], topo: &Topology, sources: &[u32], max_distance: f64) -> Vec<f64> {
    dijkstra_reached(positions, topo, sources, max_distance).0
}

/// [`dijkstra`] plus the vertices it reached (each once, in the order first reached), so that
/// a caller can walk the ball searched instead of the whole mesh (one hole of a large scan
/// touches a tiny part of it).
pub fn dijkstra_reached(positions: &[Vec3], topo: &Topology, sources: &[u32], max_distance: f64) -> (Vec<f64>, Vec<u32>) {
    let n = topo.vertex_count();
    let mut dist = vec![f64::INFINITY; n];
    let mut touched = Vec::new();
    let mut heap = BinaryHeap::new();
    if max_distance.is_nan() || max_distance < 0.0 {
        return (dist, touched);
    }
    for &s in sources {
        if (s as usize) < n && dist[s as usize] != 0.0 {
            dist[s as usize] = 0.0;
            touched.push(s);
            heap.push(Entry { dist: 0.0, vertex: s });
        }
    }
    while let Some(Entry { dist: d, vertex: v }) = heap.pop() {
        if d > dist[v as usize] {
            continue; // stale entry
        }
        let pv = positions[v as usize];
        let mut relax = |w: u32| {
            let nd = d + (positions[w as usize] - pv).norm();
            if nd <= max_distance && nd < dist[w as usize] {
                if dist[w as usize] == f64::INFINITY {
                    touched.push(w);
                }
                dist[w as usize] = nd;
                heap.push(Entry { dist: nd, vertex: w });
            }
        };
        // One-ring without allocating: the end of every outgoing half-edge, plus on a boundary
        // vertex the start of the incoming boundary half-edge that closes the fan.
        let mut last = NONE;
        for h in topo.outgoing(v) {
            relax(topo.to(h));
            last = h;
        }
        if last != NONE && topo.is_boundary_vertex(v) {
            relax(topo.from(topo.prev(last)));
        }
    }
    (dist, touched)
}
