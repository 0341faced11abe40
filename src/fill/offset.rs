//! The offset region around a hole and the working domain D (DESIGN §2.2).
//!
//! Multi-source Dijkstra from the hole's boundary vertices; a face belongs to the region when
//! one of its vertices is closer than the radius. The default radius grows until the region
//! has [`TARGET_AREA_RATIO`]× the hole's area. The region must be an annulus (Euler
//! characteristic 0, two boundary loops); when it touches another boundary or wraps around a
//! handle the radius shrinks, and the report says so.

use std::collections::HashMap;

use crate::geometry::dijkstra_reached;
use crate::mesh::holes::boundary_loops;
use crate::mesh::topology::Topology;
use crate::mesh::{Mesh, Vec3};

/// Exemplar area aimed for, as a multiple of the hole's area (DESIGN §2.2: 4–5×).
pub const TARGET_AREA_RATIO: f64 = 4.5;

/// The working domain D = offset region ∪ fill, in local indices: region vertices first
/// (`0..n_region`, `global[i]` their index in the input), then the fill's new vertices.
#[derive(Clone, Debug)]
pub struct Domain {
    pub global: Vec<u32>,
    pub n_region: usize,
    /// Input positions of the region, then the smooth fill's positions of the new vertices.
    pub positions: Vec<Vec3>,
    /// Region faces first (`0..n_region_faces`), then the fill faces.
    pub faces: Vec<[u32; 3]>,
    pub n_region_faces: usize,
    /// The hole loop in local indices.
    pub hole_loop: Vec<u32>,
    /// The outer rim of the region (D's only boundary loop), local indices.
    pub rim: Vec<u32>,
    pub radius: f64,
    /// Region area over hole area.
    pub area_ratio: f64,
    pub topology: Topology,
}

#[derive(Debug, thiserror::Error)]
pub enum OffsetError {
    #[error("no annular offset region could be found around the hole (it touches another boundary or a handle at every radius tried)")]
    NoAnnulus,
    #[error("offset region topology: {0}")]
    Topology(#[from] crate::mesh::topology::TopologyError),
}

/// Builds D for the hole `loop_vertices` of `(mesh, topo)` filled by `fill_positions` (new
/// vertices, indexed from `mesh.positions.len()` in `fill_faces`). `radius`: `None` for the
/// automatic choice. Returns the domain and warnings.
#[allow(clippy::too_many_arguments)] // the loop, its smooth fill and the radius rule: all plain data
pub fn offset_domain(
    mesh: &Mesh,
    topo: &Topology,
    loop_vertices: &[u32],
    fill_positions: &[Vec3],
    fill_faces: &[[u32; 3]],
    hole_area: f64,
    radius: Option<f64>,
    min_radius: f64,
) -> Result<(Domain, Vec<String>), OffsetError> {
    let mut warnings = Vec::new();
    let hole_radius = (hole_area / std::f64::consts::PI).sqrt();
    let search = radius.unwrap_or(0.0).max(4.0 * hole_radius).max(min_radius) + 4.0 * mean_loop_edge(mesh, loop_vertices);
    let (dist, near) = dijkstra_reached(&mesh.positions, topo, loop_vertices, search);
    // Faces reached, keyed by their closest vertex's distance: walked from the reached
    // vertices (each face once, from its smallest reached corner), not over the whole mesh.
    let faces_all = topo.faces();
    let mut reached: Vec<(f64, u32)> = Vec::new();
    for &v in &near {
        for f in topo.vertex_faces(v) {
            let face = faces_all[f as usize];
            let owner = face.iter().copied().filter(|&u| dist[u as usize].is_finite()).min();
            if owner == Some(v) {
                reached.push((face.iter().map(|&u| dist[u as usize]).fold(f64::INFINITY, f64::min), f));
            }
        }
    }
    reached.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut r = match radius {
        Some(r) => r,
        None => {
            let target = TARGET_AREA_RATIO * hole_area;
            let mut acc = 0.0;
            let mut r = f64::INFINITY;
            for &(d, f) in &reached {
                acc += 0.5 * mesh.face_normal_scaled(f as usize).norm();
                if acc >= target {
                    // include every face that shares this key distance
                    r = d * (1.0 + 1e-9) + 1e-300;
                    break;
                }
            }
            if !r.is_finite() {
                warnings.push(format!(
                    "the surface around the hole runs out: exemplar area is {:.1}× the hole's (aimed for {TARGET_AREA_RATIO}×)",
                    acc / hole_area.max(f64::MIN_POSITIVE)
                ));
                r = reached.last().map_or(0.0, |x| x.0) * (1.0 + 1e-9) + 1e-300;
            }
            r.max(min_radius)
        }
    };
    let r0 = r;
    for attempt in 0..24 {
        let count = reached.partition_point(|x| x.0 < r);
        if count == 0 {
            break;
        }
        let mut faces: Vec<u32> = reached[..count].iter().map(|x| x.1).collect();
        faces.sort_unstable();
        if let Some(dom) = try_domain(mesh, loop_vertices, &faces, fill_positions, fill_faces, r, hole_area) {
            if attempt > 0 {
                warnings.push(format!(
                    "offset radius shrunk from {r0:.4} to {r:.4} so that the region is an annulus"
                ));
            }
            return Ok((dom, warnings));
        }
        r *= 0.85;
    }
    Err(OffsetError::NoAnnulus)
}

fn mean_loop_edge(mesh: &Mesh, l: &[u32]) -> f64 {
    let n = l.len();
    (0..n)
        .map(|i| (mesh.positions[l[(i + 1) % n] as usize] - mesh.positions[l[i] as usize]).norm())
        .sum::<f64>()
        / n as f64
}

/// The domain for one set of region faces, or `None` when the region is not an annulus whose
/// inner loop is the hole (or the union with the fill is not a disk).
fn try_domain(
    mesh: &Mesh,
    loop_vertices: &[u32],
    region_faces: &[u32],
    fill_positions: &[Vec3],
    fill_faces: &[[u32; 3]],
    radius: f64,
    hole_area: f64,
) -> Option<Domain> {
    let base = mesh.positions.len() as u32;
    let mut local: HashMap<u32, u32> = HashMap::with_capacity(region_faces.len());
    let mut global = Vec::new();
    let mut positions = Vec::new();
    let mut faces = Vec::with_capacity(region_faces.len() + fill_faces.len());
    let mut area = 0.0;
    for &f in region_faces {
        area += 0.5 * mesh.face_normal_scaled(f as usize).norm();
        let lf = mesh.faces[f as usize].map(|v| {
            *local.entry(v).or_insert_with(|| {
                global.push(v);
                positions.push(mesh.positions[v as usize]);
                (global.len() - 1) as u32
            })
        });
        faces.push(lf);
    }
    // every loop vertex must be in the region
    let hole_loop: Option<Vec<u32>> = loop_vertices.iter().map(|v| local.get(v).copied()).collect();
    let hole_loop = hole_loop?;
    let n_region = global.len();
    let n_region_faces = faces.len();
    // Annulus check on the region alone.
    let region_topo = Topology::build(n_region, &faces).ok()?;
    let region_mesh = Mesh::new(positions.clone(), faces.clone());
    let loops = boundary_loops(&region_mesh, &region_topo);
    let edges = 3 * faces.len() - loops.iter().map(|l| l.boundary_edges).sum::<usize>();
    let euler = n_region as i64 - (edges / 2 + loops.iter().map(|l| l.boundary_edges).sum::<usize>()) as i64 + faces.len() as i64;
    if loops.len() != 2 || euler != 0 {
        return None;
    }
    // Append the fill.
    positions.extend_from_slice(fill_positions);
    for f in fill_faces {
        faces.push(f.map(|v| if v >= base { n_region as u32 + (v - base) } else { local[&v] }));
    }
    let topology = Topology::build(positions.len(), &faces).ok()?;
    let dmesh = Mesh::new(positions.clone(), faces.clone());
    let dl = boundary_loops(&dmesh, &topology);
    if dl.len() != 1 {
        return None;
    }
    let rim = dl.into_iter().next()?.vertices;
    for &v in &hole_loop {
        if topology.is_boundary_vertex(v) {
            return None;
        }
    }
    Some(Domain {
        global,
        n_region,
        positions,
        faces,
        n_region_faces,
        hole_loop,
        rim,
        radius,
        area_ratio: area / hole_area.max(f64::MIN_POSITIVE),
        topology,
    })
}
