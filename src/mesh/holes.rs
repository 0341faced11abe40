//! Boundary loops and their classification into holes and outer boundaries (DESIGN §2.1).

use super::topology::{NONE, Topology};
use super::{Mesh, Vec3};

/// A loop that bounds an open scan is *outer* (never filled) when the area of a fan fill of
/// it exceeds this fraction of the mesh's own area (DESIGN §2.1).
pub const DEFAULT_OUTER_AREA_FRACTION: f64 = 0.3;

/// One closed loop of boundary edges.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BoundaryLoop {
    /// Vertices in loop order; the surface lies to the left of the walk `v[i] → v[i+1]`.
    #[serde(skip)]
    pub vertices: Vec<u32>,
    /// The boundary half-edges, `half_edges[i]` from `vertices[i]` to `vertices[i+1]`.
    #[serde(skip)]
    pub half_edges: Vec<u32>,
    pub boundary_edges: usize,
    pub perimeter: f64,
    /// Area of a fan from the centroid: a cheap stand-in for the hole's area.
    pub area: f64,
    pub centroid: [f64; 3],
    /// Classified as the outer boundary of an open surface (not a hole).
    pub outer: bool,
    /// The connected component the loop bounds (its smallest vertex index), set by
    /// [`classify_outer_by_component`]; 0 before.
    #[serde(skip)]
    pub component: u32,
}

/// Every boundary loop of `topo`, in a deterministic order (by smallest half-edge index).
pub fn boundary_loops(mesh: &Mesh, topo: &Topology) -> Vec<BoundaryLoop> {
    let mut seen = vec![false; topo.half_edge_count()];
    let mut loops = Vec::new();
    for h0 in 0..topo.half_edge_count() as u32 {
        if seen[h0 as usize] || !topo.is_boundary_he(h0) {
            continue;
        }
        let mut vertices = Vec::new();
        let mut half_edges = Vec::new();
        let mut h = h0;
        loop {
            seen[h as usize] = true;
            vertices.push(topo.from(h));
            half_edges.push(h);
            h = topo.next_boundary(h);
            if h == h0 || h == NONE || seen[h as usize] {
                break;
            }
        }
        loops.push(describe_loop(mesh, vertices, half_edges));
    }
    loops
}

fn describe_loop(mesh: &Mesh, vertices: Vec<u32>, half_edges: Vec<u32>) -> BoundaryLoop {
    let pts: Vec<Vec3> = vertices.iter().map(|&v| mesh.positions[v as usize]).collect();
    let n = pts.len();
    let centroid = pts.iter().fold(Vec3::zeros(), |a, p| a + p) / n as f64;
    let mut perimeter = 0.0;
    let mut area = 0.0;
    for i in 0..n {
        let (a, b) = (pts[i], pts[(i + 1) % n]);
        perimeter += (b - a).norm();
        area += 0.5 * (a - centroid).cross(&(b - centroid)).norm();
    }
    BoundaryLoop {
        boundary_edges: n,
        vertices,
        half_edges,
        perimeter,
        area,
        centroid: [centroid.x, centroid.y, centroid.z],
        outer: false,
        component: 0,
    }
}

/// Marks outer boundaries (DESIGN §2.1, refined): the loop with the largest fan area is outer
/// when that area exceeds `fraction` of the mesh area (the rim of an open patch encloses the
/// whole patch); any other loop only when its fan area exceeds the whole mesh area (a second
/// rim, e.g. of a short open tube). This keeps a large hole in a patch a hole, which the plain
/// "fraction of the mesh area" rule would call outer. Returns how many loops were marked.
pub fn classify_outer(loops: &mut [BoundaryLoop], mesh_area: f64, fraction: f64) -> usize {
    let all: Vec<usize> = (0..loops.len()).collect();
    classify_group(loops, &all, mesh_area, fraction)
}

/// [`classify_outer`] on each connected component of the mesh alone: its loops against its own
/// area. A mesh of one piece is classified as by `classify_outer`; a separate fragment (scan
/// debris, an island floating in a hole) has its own rim as outer boundary, so `"holes":
/// "auto"` leaves it open instead of capping it into a closed pillow (against the whole
/// mesh's area its rim read as a hole). Returns how many loops were marked.
pub fn classify_outer_by_component(mesh: &Mesh, loops: &mut [BoundaryLoop], fraction: f64) -> usize {
    if loops.is_empty() {
        return 0; // a closed mesh: no components to tell apart
    }
    let component = vertex_components(mesh);
    let mut area = vec![0.0; mesh.positions.len()];
    for (f, face) in mesh.faces.iter().enumerate() {
        area[component[face[0] as usize] as usize] += 0.5 * mesh.face_normal_scaled(f).norm();
    }
    for l in loops.iter_mut() {
        l.component = l.vertices.first().map_or(0, |&v| component[v as usize]);
    }
    let mut by_component: Vec<(u32, usize)> = loops.iter().enumerate().map(|(i, l)| (l.component, i)).collect();
    by_component.sort_unstable();
    let mut count = 0;
    for group in by_component.chunk_by(|a, b| a.0 == b.0) {
        let members: Vec<usize> = group.iter().map(|&(_, i)| i).collect();
        count += classify_group(loops, &members, area[group[0].0 as usize], fraction);
    }
    count
}

/// The rule of [`classify_outer`] on the loops `members` of a surface of area `area`.
fn classify_group(loops: &mut [BoundaryLoop], members: &[usize], area: f64, fraction: f64) -> usize {
    let largest = members
        .iter()
        .copied()
        .max_by(|&a, &b| loops[a].area.total_cmp(&loops[b].area).then(b.cmp(&a)));
    let mut count = 0;
    for &i in members {
        let l = &mut loops[i];
        l.outer = if Some(i) == largest {
            l.area > fraction * area
        } else {
            l.area > area
        };
        count += l.outer as usize;
    }
    count
}

/// Pairs `(hole, piece)`: loop `piece` is the outer rim of another connected component than
/// loop `hole`'s, lying in `hole`'s opening: its centroid projects into the hole's polygon
/// (on the plane of Newell's normal through the hole's centroid) within one hole radius of
/// that plane. Such an island is surface the scanner caught inside the hole; the fill does
/// not use it (DESIGN §2.1 asks at least to say so). Reads the `outer` and `component` that
/// [`classify_outer_by_component`] set.
pub fn pieces_in_holes(mesh: &Mesh, loops: &[BoundaryLoop]) -> Vec<(usize, usize)> {
    let mut out = Vec::new();
    for (h, hole) in loops.iter().enumerate() {
        if hole.outer || hole.vertices.len() < 3 {
            continue;
        }
        // rims of other pieces (none on a mesh of one piece: nothing to project)
        let pieces: Vec<usize> = (0..loops.len())
            .filter(|&k| loops[k].outer && loops[k].component != hole.component)
            .collect();
        if pieces.is_empty() {
            continue;
        }
        let p: Vec<Vec3> = hole.vertices.iter().map(|&v| mesh.positions[v as usize]).collect();
        let c = Vec3::from(hole.centroid);
        let mut n = Vec3::zeros();
        for i in 0..p.len() {
            n += (p[i] - c).cross(&(p[(i + 1) % p.len()] - c));
        }
        let Some(n) = n.try_normalize(f64::MIN_POSITIVE) else { continue };
        let u = if n.x.abs() < 0.9 { Vec3::x() } else { Vec3::y() };
        let u = (u - n * n.dot(&u)).normalize();
        let w = n.cross(&u);
        let flat = |q: Vec3| [(q - c).dot(&u), (q - c).dot(&w)];
        let polygon: Vec<[f64; 2]> = p.iter().map(|&q| flat(q)).collect();
        let radius = p.iter().map(|q| (q - c).norm()).fold(0.0, f64::max);
        for k in pieces {
            let q = Vec3::from(loops[k].centroid);
            if (q - c).dot(&n).abs() <= radius && inside(&polygon, flat(q)) {
                out.push((h, k));
            }
        }
    }
    out
}

/// Even-odd point-in-polygon test.
fn inside(polygon: &[[f64; 2]], q: [f64; 2]) -> bool {
    let mut odd = false;
    let mut j = polygon.len() - 1;
    for i in 0..polygon.len() {
        let (a, b) = (polygon[i], polygon[j]);
        if (a[1] > q[1]) != (b[1] > q[1]) && q[0] < (b[0] - a[0]) * (q[1] - a[1]) / (b[1] - a[1]) + a[0] {
            odd = !odd;
        }
        j = i;
    }
    odd
}

/// For each vertex, the smallest vertex index of its connected component (through faces).
fn vertex_components(mesh: &Mesh) -> Vec<u32> {
    let mut parent: Vec<u32> = (0..mesh.positions.len() as u32).collect();
    fn root(parent: &mut [u32], mut v: u32) -> u32 {
        while parent[v as usize] != v {
            let up = parent[parent[v as usize] as usize];
            parent[v as usize] = up;
            v = up;
        }
        v
    }
    for f in &mesh.faces {
        for k in 1..3 {
            let (a, b) = (root(&mut parent, f[0]), root(&mut parent, f[k]));
            if a != b {
                let (lo, hi) = (a.min(b), a.max(b));
                parent[hi as usize] = lo;
            }
        }
    }
    (0..mesh.positions.len() as u32).map(|v| root(&mut parent, v)).collect()
}
