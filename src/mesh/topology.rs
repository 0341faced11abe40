//! Half-edge topology over an indexed triangle list, with O(1) opposite / next / boundary
//! queries and one-ring circulation.
//!
//! Half-edge `h = 3·f + i` runs from corner `i` of face `f` to corner `i + 1`; `next` and `prev`
//! are arithmetic, `opposite` is stored. Building it checks that the mesh is an oriented
//! 2-manifold with boundary: every edge has one or two faces, two faces sharing an edge use it
//! in opposite directions, and every vertex has a single fan of faces (no bow-ties).

use std::fmt;

/// Marker for "no half-edge" (the opposite of a boundary half-edge, an isolated vertex).
pub const NONE: u32 = u32::MAX;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum TopologyError {
    #[error("face {face} references vertex {index}, but the mesh has {vertex_count} vertices")]
    IndexOutOfRange { face: usize, index: u32, vertex_count: usize },
    #[error("edge ({a}, {b}) is shared by {faces} faces (non-manifold edge)")]
    NonManifoldEdge { a: u32, b: u32, faces: usize },
    #[error("faces {f1} and {f2} traverse edge ({a}, {b}) in the same direction (inconsistent orientation)")]
    InconsistentOrientation { a: u32, b: u32, f1: usize, f2: usize },
    #[error("vertex {vertex} joins {fans} separate fans of faces (non-manifold 'bow-tie' vertex)")]
    NonManifoldVertex { vertex: u32, fans: usize },
    #[error("the surface cannot be oriented consistently (Möbius-like) around edge ({a}, {b})")]
    NonOrientable { a: u32, b: u32 },
    #[error("face {face} repeats vertex {vertex} (degenerate face)")]
    DegenerateFace { face: usize, vertex: u32 },
    #[error("the mesh is too large: {what} {count} exceeds the 32-bit index limit")]
    TooLarge { what: &'static str, count: usize },
}

/// Half-edge connectivity of a triangle mesh.
#[derive(Clone)]
pub struct Topology {
    faces: Vec<[u32; 3]>,
    opposite: Vec<u32>,
    /// One outgoing half-edge per vertex; for a boundary vertex the outgoing boundary one,
    /// so that circulation starting there visits the whole fan.
    vertex_he: Vec<u32>,
}

impl fmt::Debug for Topology {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Topology")
            .field("vertices", &self.vertex_he.len())
            .field("faces", &self.faces.len())
            .finish()
    }
}

impl Topology {
    /// Builds the topology, failing with the first violation found (index, edge or vertex
    /// named). Run [`orient_faces`] first to repair orientation where possible.
    pub fn build(vertex_count: usize, faces: &[[u32; 3]]) -> Result<Topology, TopologyError> {
        if vertex_count >= NONE as usize {
            return Err(TopologyError::TooLarge {
                what: "vertex count",
                count: vertex_count,
            });
        }
        if faces.len() >= (NONE as usize) / 3 {
            return Err(TopologyError::TooLarge {
                what: "face count",
                count: faces.len(),
            });
        }
        for (fi, f) in faces.iter().enumerate() {
            for &v in f {
                if v as usize >= vertex_count {
                    return Err(TopologyError::IndexOutOfRange {
                        face: fi,
                        index: v,
                        vertex_count,
                    });
                }
            }
            if f[0] == f[1] || f[1] == f[2] || f[0] == f[2] {
                let vertex = if f[0] == f[1] || f[0] == f[2] { f[0] } else { f[1] };
                return Err(TopologyError::DegenerateFace { face: fi, vertex });
            }
        }
        let out = OutgoingLists::new(vertex_count, faces);
        let nhe = faces.len() * 3;
        let mut opposite = vec![NONE; nhe];
        // Vertex by vertex, each outgoing half-edge a→b is matched against a's own targets
        // (a second a→b is an orientation clash or a third face) and b's (the twin b→a), looked
        // up in the per-vertex lists sorted by target: O(log valence) per half-edge, so that
        // one vertex shared by a million faces (a big polygon's fan, a crafted file) costs
        // no more than a million ordinary vertices. (A linear scan of both rings was
        // O(Σ valence²): 10¹² compares for that fan.)
        for a in 0..vertex_count as u32 {
            let hs_a = out.of(a).0;
            for &h in hs_a {
                if opposite[h as usize] != NONE {
                    // matched from its twin's side, where the same counts were checked
                    continue;
                }
                let b = faces[h as usize / 3][(h as usize % 3 + 1) % 3];
                let run_a = out.with_target(a, b);
                let same = run_a.len();
                let twin = run_a.iter().map(|&(_, g)| g).find(|&g| g != h).unwrap_or(NONE);
                let run_b = out.with_target(b, a);
                let twins = run_b.len();
                let opp = run_b.last().map_or(NONE, |&(_, g)| g);
                if same + twins > 2 {
                    return Err(TopologyError::NonManifoldEdge {
                        a: a.min(b),
                        b: a.max(b),
                        faces: same + twins,
                    });
                }
                if same == 2 {
                    return Err(TopologyError::InconsistentOrientation {
                        a,
                        b,
                        f1: (h / 3).min(twin / 3) as usize,
                        f2: (h / 3).max(twin / 3) as usize,
                    });
                }
                opposite[h as usize] = opp;
                if opp != NONE {
                    opposite[opp as usize] = h;
                }
            }
        }
        let mut vertex_he = vec![NONE; vertex_count];
        for v in 0..vertex_count as u32 {
            let list = out.of(v).0;
            if list.is_empty() {
                continue;
            }
            let start = list.iter().copied().find(|&h| opposite[h as usize] == NONE).unwrap_or(list[0]);
            vertex_he[v as usize] = start;
            // Count the fan reached from `start`; any outgoing half-edge not reached lies in
            // another fan (bow-tie).
            let mut reached = 0usize;
            let mut h = start;
            loop {
                reached += 1;
                let p = prev_he(h);
                let o = opposite[p as usize];
                if o == NONE || o == start || reached > list.len() {
                    break;
                }
                h = o;
            }
            if reached != list.len() {
                let fans = count_fans(list, &opposite);
                return Err(TopologyError::NonManifoldVertex { vertex: v, fans });
            }
        }
        Ok(Topology {
            faces: faces.to_vec(),
            opposite,
            vertex_he,
        })
    }

    pub fn vertex_count(&self) -> usize {
        self.vertex_he.len()
    }
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.faces
    }
    pub fn half_edge_count(&self) -> usize {
        self.opposite.len()
    }

    /// Start vertex of half-edge `h`.
    #[inline]
    pub fn from(&self, h: u32) -> u32 {
        he_ends(&self.faces, h as usize).0
    }
    /// End vertex of half-edge `h`.
    #[inline]
    pub fn to(&self, h: u32) -> u32 {
        he_ends(&self.faces, h as usize).1
    }
    #[inline]
    pub fn next(&self, h: u32) -> u32 {
        next_he(h)
    }
    #[inline]
    pub fn prev(&self, h: u32) -> u32 {
        prev_he(h)
    }
    /// Opposite half-edge, or [`NONE`] on the boundary.
    #[inline]
    pub fn opposite(&self, h: u32) -> u32 {
        self.opposite[h as usize]
    }
    #[inline]
    pub fn face_of(&self, h: u32) -> u32 {
        h / 3
    }
    #[inline]
    pub fn is_boundary_he(&self, h: u32) -> bool {
        self.opposite[h as usize] == NONE
    }
    /// Whether `v` lies on a boundary (isolated vertices count as not on a boundary).
    #[inline]
    pub fn is_boundary_vertex(&self, v: u32) -> bool {
        let h = self.vertex_he[v as usize];
        h != NONE && self.opposite[h as usize] == NONE
    }
    #[inline]
    pub fn is_isolated(&self, v: u32) -> bool {
        self.vertex_he[v as usize] == NONE
    }
    /// The outgoing half-edge circulation starts from (the boundary one on a boundary vertex).
    #[inline]
    pub fn vertex_half_edge(&self, v: u32) -> u32 {
        self.vertex_he[v as usize]
    }

    /// Outgoing half-edges of `v`, one per incident face, in fan order. On a boundary vertex the
    /// first is the outgoing boundary half-edge; the fan's last edge (incoming boundary) is
    /// `prev` of the last item.
    pub fn outgoing(&self, v: u32) -> Outgoing<'_> {
        let start = self.vertex_he[v as usize];
        Outgoing {
            topo: self,
            start,
            cur: start,
        }
    }

    /// One-ring neighbours of `v` in fan order (on a boundary vertex both ends are included).
    pub fn neighbors(&self, v: u32) -> Vec<u32> {
        let mut out = Vec::with_capacity(8);
        let mut last = NONE;
        for h in self.outgoing(v) {
            out.push(self.to(h));
            last = h;
        }
        if last != NONE && self.is_boundary_vertex(v) {
            out.push(self.from(self.prev(last)));
        }
        out
    }

    /// Faces incident to `v`.
    pub fn vertex_faces(&self, v: u32) -> impl Iterator<Item = u32> + '_ {
        self.outgoing(v).map(|h| h / 3)
    }

    /// Every boundary half-edge's successor along the boundary loop (same orientation as the
    /// half-edge: the loop runs with the surface on its left).
    pub fn next_boundary(&self, h: u32) -> u32 {
        debug_assert!(self.is_boundary_he(h));
        let v = self.to(h);
        self.vertex_he[v as usize]
    }
}

/// Iterator over the outgoing half-edges of a vertex (see [`Topology::outgoing`]).
pub struct Outgoing<'a> {
    topo: &'a Topology,
    start: u32,
    cur: u32,
}

impl Iterator for Outgoing<'_> {
    type Item = u32;
    fn next(&mut self) -> Option<u32> {
        if self.cur == NONE {
            return None;
        }
        let h = self.cur;
        let o = self.topo.opposite[prev_he(h) as usize];
        self.cur = if o == self.start { NONE } else { o };
        Some(h)
    }
}

#[inline]
fn next_he(h: u32) -> u32 {
    if h % 3 == 2 { h - 2 } else { h + 1 }
}
#[inline]
fn prev_he(h: u32) -> u32 {
    if h.is_multiple_of(3) { h + 2 } else { h - 1 }
}
#[inline]
fn he_ends(faces: &[[u32; 3]], h: usize) -> (u32, u32) {
    let f = &faces[h / 3];
    let i = h % 3;
    (f[i], f[(i + 1) % 3])
}

/// Outgoing half-edges per vertex in CSR form (counting sort over half-edge origins).
struct OutgoingLists {
    offsets: Vec<u32>,
    /// Outgoing half-edges, grouped by start vertex, in face order.
    items: Vec<u32>,
    /// The same groups as (end vertex, half-edge), each sorted.
    by_target: Vec<(u32, u32)>,
}

impl OutgoingLists {
    fn new(vertex_count: usize, faces: &[[u32; 3]]) -> Self {
        let mut offsets = vec![0u32; vertex_count + 1];
        for f in faces {
            for &v in f {
                offsets[v as usize + 1] += 1;
            }
        }
        for i in 0..vertex_count {
            offsets[i + 1] += offsets[i];
        }
        let mut fill = offsets.clone();
        let mut items = vec![0u32; faces.len() * 3];
        let mut by_target = vec![(0u32, 0u32); faces.len() * 3];
        for (fi, f) in faces.iter().enumerate() {
            for (i, &v) in f.iter().enumerate() {
                let slot = fill[v as usize] as usize;
                items[slot] = (3 * fi + i) as u32;
                by_target[slot] = (f[(i + 1) % 3], (3 * fi + i) as u32);
                fill[v as usize] += 1;
            }
        }
        for v in 0..vertex_count {
            by_target[offsets[v] as usize..offsets[v + 1] as usize].sort_unstable();
        }
        OutgoingLists { offsets, items, by_target }
    }
    fn range(&self, v: u32) -> std::ops::Range<usize> {
        self.offsets[v as usize] as usize..self.offsets[v as usize + 1] as usize
    }
    /// The outgoing half-edges of `v` (in face order) and, sorted, their (end, half-edge)
    /// pairs.
    fn of(&self, v: u32) -> (&[u32], &[(u32, u32)]) {
        let r = self.range(v);
        (&self.items[r.clone()], &self.by_target[r])
    }
    /// The (end, half-edge) pairs of `v`'s outgoing half-edges that end at `t`.
    fn with_target(&self, v: u32, t: u32) -> &[(u32, u32)] {
        let sorted = self.of(v).1;
        let lo = sorted.partition_point(|&(x, _)| x < t);
        let hi = lo + sorted[lo..].partition_point(|&(x, _)| x == t);
        &sorted[lo..hi]
    }
}

/// Number of fans among the outgoing half-edges `list` of one vertex.
fn count_fans(list: &[u32], opposite: &[u32]) -> usize {
    let mut seen = vec![false; list.len()];
    // half-edge → its index in `list`, by binary search (a linear search per step was
    // quadratic in the valence)
    let mut index: Vec<(u32, usize)> = list.iter().copied().zip(0..).collect();
    index.sort_unstable();
    let position = |h: u32| index.binary_search_by_key(&h, |&(g, _)| g).ok().map(|i| index[i].1);
    let mut fans = 0;
    for i in 0..list.len() {
        if seen[i] {
            continue;
        }
        fans += 1;
        // Walk both directions from list[i], marking members of this fan.
        let mut stack = vec![list[i]];
        while let Some(h) = stack.pop() {
            let Some(k) = position(h) else { continue };
            if seen[k] {
                continue;
            }
            seen[k] = true;
            let o = opposite[prev_he(h) as usize];
            if o != NONE {
                stack.push(o);
            }
            let back = opposite[h as usize];
            if back != NONE {
                stack.push(next_he(back));
            }
        }
    }
    fans
}

/// Makes face orientations consistent across shared edges by flipping faces (breadth-first
/// over each connected component, the first face of a component keeping its orientation).
/// Returns the number of faces flipped. Fails on non-manifold edges and non-orientable
/// surfaces; index range must have been checked before.
pub fn orient_faces(vertex_count: usize, faces: &mut [[u32; 3]]) -> Result<usize, TopologyError> {
    // Undirected edge → incident (face, corner) list, via sorting.
    let mut edges: Vec<(u32, u32, u32)> = Vec::with_capacity(faces.len() * 3);
    for (fi, f) in faces.iter().enumerate() {
        for i in 0..3 {
            let (a, b) = (f[i], f[(i + 1) % 3]);
            edges.push((a.min(b), a.max(b), fi as u32));
        }
    }
    let _ = vertex_count;
    edges.sort_unstable();
    // face adjacency through manifold edges
    let mut adj: Vec<Vec<u32>> = vec![Vec::new(); faces.len()];
    let mut i = 0;
    while i < edges.len() {
        let mut j = i + 1;
        while j < edges.len() && edges[j].0 == edges[i].0 && edges[j].1 == edges[i].1 {
            j += 1;
        }
        if j - i > 2 {
            return Err(TopologyError::NonManifoldEdge {
                a: edges[i].0,
                b: edges[i].1,
                faces: j - i,
            });
        }
        if j - i == 2 && edges[i].2 != edges[i + 1].2 {
            adj[edges[i].2 as usize].push(edges[i + 1].2);
            adj[edges[i + 1].2 as usize].push(edges[i].2);
        }
        i = j;
    }
    let dir = |f: &[u32; 3], a: u32, b: u32| -> Option<bool> {
        for i in 0..3 {
            if f[i] == a && f[(i + 1) % 3] == b {
                return Some(true);
            }
            if f[i] == b && f[(i + 1) % 3] == a {
                return Some(false);
            }
        }
        None
    };
    let mut state = vec![0u8; faces.len()]; // 0 unvisited, 1 visited
    let mut flipped = 0;
    let mut queue = std::collections::VecDeque::new();
    for seed in 0..faces.len() {
        if state[seed] != 0 {
            continue;
        }
        state[seed] = 1;
        queue.push_back(seed as u32);
        while let Some(f) = queue.pop_front() {
            let fv = faces[f as usize];
            for &g in &adj[f as usize] {
                // shared edge(s) of f and g
                for i in 0..3 {
                    let (a, b) = (fv[i], fv[(i + 1) % 3]);
                    let Some(same_dir) = dir(&faces[g as usize], a, b) else { continue };
                    if state[g as usize] == 0 {
                        if same_dir {
                            faces[g as usize].swap(1, 2);
                            flipped += 1;
                        }
                        state[g as usize] = 1;
                        queue.push_back(g);
                    } else if same_dir {
                        return Err(TopologyError::NonOrientable { a: a.min(b), b: a.max(b) });
                    }
                }
            }
        }
    }
    Ok(flipped)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fan of `n` triangles around vertex 0, rim vertices `first..first + n` (closed: the
    /// last triangle joins the rim's ends, a disk with the centre interior).
    fn fan(n: u32, first: u32, closed: bool) -> Vec<[u32; 3]> {
        let m = if closed { n } else { n - 1 };
        (0..m).map(|i| [0, first + i, first + (i + 1) % n]).collect()
    }

    #[test]
    fn a_vertex_of_large_valence_builds_and_walks() {
        // One vertex shared by 60,000 triangles (a big polygon's fan triangulation).
        let n = 60_000;
        let faces = fan(n, 1, true);
        let t = Topology::build(n as usize + 1, &faces).expect("a closed fan is a disk");
        assert!(!t.is_boundary_vertex(0));
        assert_eq!(t.outgoing(0).count(), n as usize);
        assert!((1..=n).all(|v| t.is_boundary_vertex(v)));
        for h in 0..faces.len() as u32 * 3 {
            let o = t.opposite(h);
            assert!(o == NONE || t.opposite(o) == h, "twins pair up");
        }
    }

    #[test]
    fn defects_at_a_vertex_of_large_valence_are_still_found() {
        let n = 30_000;
        // two fans sharing only their centre: a bow-tie
        let mut faces = fan(n, 1, false);
        faces.extend(fan(n, n + 1, false));
        match Topology::build(2 * n as usize + 1, &faces) {
            Err(TopologyError::NonManifoldVertex { vertex: 0, fans: 2 }) => {}
            other => panic!("expected a bow-tie at vertex 0, got {other:?}"),
        }
        // a third face on a spoke of the fan
        let mut faces = fan(n, 1, true);
        faces.push([0, 5, n + 1]);
        match Topology::build(n as usize + 2, &faces) {
            Err(TopologyError::NonManifoldEdge { a: 0, b: 5, faces: 3 }) => {}
            other => panic!("expected a three-face edge 0–5, got {other:?}"),
        }
        // one face turned over
        let mut faces = fan(n, 1, true);
        faces[100].swap(1, 2);
        assert!(matches!(
            Topology::build(n as usize + 1, &faces),
            Err(TopologyError::InconsistentOrientation { .. })
        ));
    }
}
