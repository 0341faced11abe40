//! The smooth fill of one hole (DESIGN §2.4): triangulate, refine, fair.

use std::time::Instant;

use super::fair::{FairError, fair_patch, fair_patch_curvature};
use super::refine::{Patch, RefineError, RefineParams, refine_patch};
use super::triangulate::{TriangulateParams, triangulate_hole};
use super::{Stage, StageTime};
use crate::mesh::Vec3;
use crate::mesh::topology::Topology;

/// Parameters of the smooth fill.
#[derive(Clone, Debug, Default)]
pub struct SmoothFillParams {
    pub triangulate: TriangulateParams,
    pub refine: RefineParams,
    /// Fairing order (default [`Continuity::Tangent`], DESIGN §2.4 step 3).
    pub continuity: Continuity,
}

impl SmoothFillParams {
    /// The patch layout the relief mode builds on (its triangles become the relief fill's):
    /// loops longer than 96 vertices split by straight chords, and the triangulation flipped to
    /// Delaunay before refinement (see [`RefineParams::delaunay_input`]). The smooth mode's
    /// defaults (one dynamic program up to 256 vertices, no initial flips) bring a cylinder
    /// hole's fill closer to the cylinder, but on the relief mode's patch they moved the
    /// public cases' pattern scores by up to ±0.16 both ways (mean 0.854 → 0.835) with no
    /// gain, so the relief mode keeps the layout it was measured with.
    pub fn relief_patch(continuity: Continuity) -> Self {
        SmoothFillParams {
            triangulate: TriangulateParams {
                max_dp_vertices: 96,
                curved_chords: false,
            },
            refine: RefineParams {
                delaunay_input: true,
                ..RefineParams::default()
            },
            continuity,
        }
    }
}

/// How the faired patch meets the surface.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Continuity {
    /// Δ²x = 0 with the loop and its outer ring fixed: tangent planes continue.
    #[default]
    Tangent,
    /// Δ³x = 0 with the loop and two outer rings fixed: curvature continues too.
    Curvature,
}

/// A hole's new geometry. Face indices below `base` name original vertices; an index `i ≥
/// base` names `new_positions[i − base]`, where `base` is the vertex count of the mesh the
/// patch was made for.
#[derive(Clone, Debug, Default)]
pub struct HolePatch {
    pub base: u32,
    pub new_positions: Vec<Vec3>,
    pub faces: Vec<[u32; 3]>,
    /// Time spent in each stage of this hole's fill (the relief stages append theirs).
    pub stage_times: Vec<StageTime>,
    /// What needs a look: the fill is worse for it, or may be.
    pub warnings: Vec<String>,
    /// What the fill did on its own that needs no action (a long loop split by chords, bridges
    /// avoided).
    pub notes: Vec<String>,
}

/// Unit normal of face `f` (zero for a degenerate face).
pub(crate) fn face_unit_normal(positions: &[Vec3], face: [u32; 3]) -> Vec3 {
    let [a, b, c] = face.map(|v| positions[v as usize]);
    let n = (b - a).cross(&(c - a));
    let l = n.norm();
    if l > 0.0 { n / l } else { Vec3::zeros() }
}

/// Dihedral angle (degrees) across a rim edge above which the patch folds back against the
/// surface instead of continuing it. No fill of the public cases, of `bench/cut_holes.py`'s or
/// of `bench/other_scans.py`'s holes reaches 105° (both modes) except one that cuts off the
/// tip of the bunny's ear: a loop that runs around a feature one or two edges thick, where the
/// fill meets the surface at up to 176°.
pub const FOLD_DEGREES: f64 = 120.0;

/// The rim edges where `patch` folds back against the surface (dihedral angle between the
/// original face and the patch face across a loop edge above [`FOLD_DEGREES`]), and the largest
/// rim dihedral angle in degrees. `loop_half_edges` are the loop's boundary half-edges of `topo`
/// (their faces are the original ones, on `positions`).
pub fn rim_folds(positions: &[Vec3], topo: &Topology, loop_half_edges: &[u32], patch: &HolePatch) -> (usize, f64) {
    let faces = topo.faces();
    let at = |v: u32| {
        if v < patch.base {
            positions[v as usize]
        } else {
            patch.new_positions[(v - patch.base) as usize]
        }
    };
    // The patch face on each directed edge between two original vertices (the loop's edges
    // among them, run against the loop).
    let mut patch_face = std::collections::HashMap::new();
    for f in &patch.faces {
        for k in 0..3 {
            let (a, b) = (f[k], f[(k + 1) % 3]);
            if a < patch.base && b < patch.base {
                patch_face.insert((a, b), *f);
            }
        }
    }
    let (mut folds, mut worst) = (0, 0.0f64);
    for &h in loop_half_edges {
        let (a, b) = (topo.from(h), topo.to(h));
        let Some(pf) = patch_face.get(&(b, a)) else { continue };
        let n_orig = face_unit_normal(positions, faces[topo.face_of(h) as usize]);
        let [p, q, r] = pf.map(at);
        let n_patch = {
            let n = (q - p).cross(&(r - p));
            let l = n.norm();
            if l > 0.0 { n / l } else { continue }
        };
        let angle = n_orig.dot(&n_patch).clamp(-1.0, 1.0).acos().to_degrees();
        worst = worst.max(angle);
        if angle > FOLD_DEGREES {
            folds += 1;
        }
    }
    (folds, worst)
}

/// Fills the loop `loop_vertices` (with its boundary half-edges `loop_half_edges`, surface on
/// the left) of the mesh `(positions, topo)` smoothly.
pub fn smooth_fill(
    positions: &[Vec3],
    topo: &Topology,
    loop_vertices: &[u32],
    loop_half_edges: &[u32],
    params: &SmoothFillParams,
    canceled: &dyn Fn() -> bool,
    stage: &dyn Fn(Stage),
) -> Result<HolePatch, FairError> {
    let n = loop_vertices.len();
    let base = positions.len() as u32;
    let faces = topo.faces();
    let mut times = Vec::new();
    let mut warnings = Vec::new();
    let mut notes = Vec::new();

    stage(Stage::Triangulate);
    let t0 = Instant::now();
    let pts: Vec<Vec3> = loop_vertices.iter().map(|&v| positions[v as usize]).collect();
    let edge_normals: Vec<Vec3> = loop_half_edges
        .iter()
        .map(|&h| face_unit_normal(positions, faces[topo.face_of(h) as usize]))
        .collect();
    let vertex_normals: Vec<Vec3> = loop_vertices
        .iter()
        .map(|&v| {
            let s: Vec3 = topo
                .vertex_faces(v)
                .map(|f| {
                    let [a, b, c] = faces[f as usize].map(|i| positions[i as usize]);
                    (b - a).cross(&(c - a))
                })
                .sum();
            let l = s.norm();
            if l > 0.0 { s / l } else { s }
        })
        .collect();
    // Bridges: loop vertices already joined by a surface edge that is not a loop edge.
    let mut forbidden = std::collections::HashSet::new();
    {
        let index_of: std::collections::HashMap<u32, u32> = loop_vertices.iter().enumerate().map(|(i, &v)| (v, i as u32)).collect();
        for (i, &v) in loop_vertices.iter().enumerate() {
            for u in topo.neighbors(v) {
                if let Some(&j) = index_of.get(&u) {
                    let (a, b) = ((i as u32).min(j), (i as u32).max(j));
                    let consecutive = b == a + 1 || (a == 0 && b as usize == n - 1);
                    if !consecutive {
                        forbidden.insert((a, b));
                    }
                }
            }
        }
    }
    if !forbidden.is_empty() {
        notes.push(format!("{} surface edge(s) bridge the loop; the fill avoids them", forbidden.len()));
    }
    let tri =
        triangulate_hole(&pts, &edge_normals, &vertex_normals, &forbidden, &params.triangulate, canceled).ok_or(FairError::Canceled)?;
    if tri.splits > 0 {
        notes.push(format!("loop of {n} edges split by {} chord(s) before triangulation", tri.splits));
    }
    if tri.folded_fans > 0 {
        return Err(FairError::Patch(format!(
            "no triangulation of the loop avoids the surface edges that bridge it (or edges its other pieces hold), and a fan around an inserted centre folds ({} piece(s))",
            tri.folded_fans
        )));
    }
    if tri.fans > 0 {
        warnings.push(format!(
            "{} piece(s) of the loop filled around an inserted centre: every triangulation of their vertices uses a bridge (or an edge another piece holds)",
            tri.fans
        ));
    }
    times.push(StageTime {
        stage: Stage::Triangulate.name(),
        seconds: t0.elapsed().as_secs_f64(),
    });

    stage(Stage::Refine);
    let t1 = Instant::now();
    let mean_edge = (0..n).map(|i| (pts[(i + 1) % n] - pts[i]).norm()).sum::<f64>() / n as f64;
    let mut sigma: Vec<f64> = (0..n)
        .map(|i| 0.5 * ((pts[(i + 1) % n] - pts[i]).norm() + (pts[i] - pts[(i + n - 1) % n]).norm()))
        .collect();
    sigma.extend(std::iter::repeat_n(mean_edge, tri.extra_points.len()));
    let mut patch_positions = pts.clone();
    patch_positions.extend_from_slice(&tri.extra_points);
    let mut patch = Patch {
        positions: patch_positions,
        sigma,
        triangles: tri.triangles,
        forbidden,
    };
    refine_patch(&mut patch, &params.refine, canceled).map_err(|e| match e {
        RefineError::Canceled => FairError::Canceled,
        RefineError::Patch(e) => FairError::Patch(e),
    })?;
    if canceled() {
        return Err(FairError::Canceled);
    }
    times.push(StageTime {
        stage: Stage::Refine.name(),
        seconds: t1.elapsed().as_secs_f64(),
    });

    // Local mesh for fairing: the patch plus every original face touching the loop.
    stage(Stage::Fair);
    let t2 = Instant::now();
    let np = patch.positions.len();
    let mut local_of = std::collections::HashMap::<u32, u32>::new();
    for (i, &v) in loop_vertices.iter().enumerate() {
        local_of.insert(v, i as u32);
    }
    let mut local_positions = patch.positions.clone();
    let mut local_faces = patch.triangles.clone();
    // Faces around the loop: the loop's own (tangent fairing reads the outer ring), or those of
    // the loop and its first two outer rings (curvature fairing reads two rings, and the
    // second ring's Laplacian needs its whole fan).
    let mut around: Vec<u32> = loop_vertices.to_vec();
    if params.continuity == Continuity::Curvature {
        let mut seen: std::collections::HashSet<u32> = loop_vertices.iter().copied().collect();
        let mut frontier: Vec<u32> = loop_vertices.to_vec();
        for _ in 0..2 {
            let mut next: Vec<u32> = frontier
                .iter()
                .flat_map(|&v| topo.neighbors(v))
                .filter(|&u| seen.insert(u))
                .collect();
            next.sort_unstable();
            around.extend_from_slice(&next);
            frontier = next;
        }
    }
    let mut ring_faces: Vec<u32> = around.iter().flat_map(|&v| topo.vertex_faces(v)).collect();
    ring_faces.sort_unstable();
    ring_faces.dedup();
    for f in ring_faces {
        let lf = faces[f as usize].map(|v| {
            *local_of.entry(v).or_insert_with(|| {
                local_positions.push(positions[v as usize]);
                (local_positions.len() - 1) as u32
            })
        });
        local_faces.push(lf);
    }
    let free: Vec<bool> = (0..local_positions.len()).map(|i| i >= n && i < np).collect();
    let guarded = match params.continuity {
        Continuity::Tangent => fair_patch(&mut local_positions, &local_faces, &free)?,
        Continuity::Curvature => fair_patch_curvature(&mut local_positions, &local_faces, &free)?,
    };
    if guarded > 0 {
        warnings.push(format!("{guarded} near-degenerate triangle(s) guarded in the fairing weights"));
    }
    times.push(StageTime {
        stage: Stage::Fair.name(),
        seconds: t2.elapsed().as_secs_f64(),
    });

    // Map back: loop-local i < n → original vertex, n.. → new vertices.
    let to_global = |i: u32| {
        if (i as usize) < n {
            loop_vertices[i as usize]
        } else {
            base + (i - n as u32)
        }
    };
    Ok(HolePatch {
        base,
        new_positions: local_positions[n..np].to_vec(),
        faces: patch.triangles.iter().map(|t| t.map(to_global)).collect(),
        stage_times: times,
        warnings,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::{HolePatch, SmoothFillParams, rim_folds, smooth_fill};
    use crate::mesh::generate::square_grid;
    use crate::mesh::holes::boundary_loops;
    use crate::mesh::topology::Topology;
    use crate::mesh::{Mesh, Vec3};

    /// The seven-vertex torus (the triangular lattice with labels x + 3y mod 7: every two
    /// vertices are joined by an edge) without vertex 0's star: a hexagonal hole every diagonal
    /// of which is a surface edge, as at a handle, so every triangulation of its vertices needs
    /// a bridge. The loop is laid out as a planar regular hexagon (the other faces, all chords
    /// of it, overlap; the fill reads only the loop and its faces' orientation). The whole smooth
    /// fill closes it around an inserted centre, says so, and uses no bridge.
    #[test]
    fn a_hole_whose_every_diagonal_is_a_surface_edge_is_closed_around_an_inserted_centre() {
        let torus: Vec<[u32; 3]> = (0..7u32)
            .flat_map(|i| [[i, (i + 1) % 7, (i + 3) % 7], [i, (i + 3) % 7, (i + 2) % 7]])
            .collect();
        let closed_torus = Topology::build(7, &torus).expect("a closed oriented manifold");
        assert!((0..closed_torus.half_edge_count() as u32).all(|h| !closed_torus.is_boundary_he(h)));
        let faces: Vec<[u32; 3]> = torus.iter().copied().filter(|f| !f.contains(&0)).collect();
        let topo = Topology::build(7, &faces).unwrap();
        let ring = boundary_loops(&Mesh::new(vec![Vec3::zeros(); 7], faces.clone()), &topo);
        assert_eq!(ring.len(), 1);
        // clockwise seen from +z: the surface lies to the left of the walk, outside the hexagon
        let mut positions = vec![Vec3::zeros(); 7];
        for (k, &v) in ring[0].vertices.iter().enumerate() {
            let a = -(k as f64) * std::f64::consts::TAU / 6.0;
            positions[v as usize] = Vec3::new(a.cos(), a.sin(), 0.0);
        }
        let mesh = Mesh::new(positions, faces);
        let hole = &boundary_loops(&mesh, &topo)[0];
        assert_eq!(hole.vertices.len(), 6);
        let edges: std::collections::HashSet<(u32, u32)> = mesh
            .faces
            .iter()
            .flat_map(|f| (0..3).map(move |k| (f[k].min(f[(k + 1) % 3]), f[k].max(f[(k + 1) % 3]))))
            .collect();
        assert_eq!(edges.len(), 15, "the six vertices are all joined: 6 loop edges and 9 bridges");

        let patch = smooth_fill(
            &mesh.positions,
            &topo,
            &hole.vertices,
            &hole.half_edges,
            &SmoothFillParams::default(),
            &|| false,
            &|_| {},
        )
        .expect("the hole is filled");
        assert!(
            patch.warnings.iter().any(|w| w.contains("around an inserted centre")),
            "{:?}",
            patch.warnings
        );
        assert!(!patch.new_positions.is_empty());
        assert!(patch.new_positions.iter().all(|p| p.iter().all(|c| c.is_finite())));
        // no patch triangle joins two original vertices by anything but a loop edge
        let loop_edges: std::collections::HashSet<(u32, u32)> = hole
            .half_edges
            .iter()
            .map(|&h| (topo.from(h).min(topo.to(h)), topo.from(h).max(topo.to(h))))
            .collect();
        for f in &patch.faces {
            for k in 0..3 {
                let (a, b) = (f[k].min(f[(k + 1) % 3]), f[k].max(f[(k + 1) % 3]));
                if b < patch.base {
                    assert!(loop_edges.contains(&(a, b)), "bridge ({a}, {b}) used in {f:?}");
                }
            }
        }
        // the torus is closed again: an oriented manifold without boundary
        let n = patch.base as usize + patch.new_positions.len();
        let closed: Vec<[u32; 3]> = mesh.faces.iter().chain(&patch.faces).copied().collect();
        let whole = Topology::build(n, &closed).expect("a manifold");
        assert!(
            (0..whole.half_edge_count() as u32).all(|h| !whole.is_boundary_he(h)),
            "no boundary left"
        );
    }

    /// A flat 8 × 8 grid without the 2 × 2 square of cells at its centre, closed by a fan: flat
    /// from the hole's centre, folded back under the surface on one side from a centre far
    /// outside the hole.
    #[test]
    fn a_fan_from_outside_the_hole_folds_back_on_one_side() {
        let mut mesh = square_grid(8, 8, 1.0);
        let inside = |f: &[u32; 3], pos: &[Vec3]| {
            let c = f.iter().map(|&v| pos[v as usize]).sum::<Vec3>() / 3.0;
            (c.x - 4.0).abs() < 1.0 && (c.y - 4.0).abs() < 1.0
        };
        let pos = mesh.positions.clone();
        mesh.faces.retain(|f| !inside(f, &pos));
        let topo = Topology::build(mesh.positions.len(), &mesh.faces).unwrap();
        let hole = boundary_loops(&mesh, &topo)
            .into_iter()
            .find(|l| {
                l.vertices
                    .iter()
                    .all(|&v| (pos[v as usize] - Vec3::new(4.0, 4.0, 0.0)).norm() < 2.0)
            })
            .expect("the inner loop");
        let base = mesh.positions.len() as u32;
        let n = hole.vertices.len();
        let fan = |centre: Vec3| HolePatch {
            base,
            new_positions: vec![centre],
            // against the loop's direction: the patch lies on the hole's side of each edge
            faces: (0..n).map(|i| [hole.vertices[(i + 1) % n], hole.vertices[i], base]).collect(),
            ..HolePatch::default()
        };
        let (folds, worst) = rim_folds(&mesh.positions, &topo, &hole.half_edges, &fan(Vec3::new(4.0, 4.0, 0.0)));
        assert_eq!(folds, 0);
        assert!(worst < 1e-9, "a flat fan: {worst}°");
        // from x = 9, just under the surface: the faces on the loop's x = 5 side run back under
        // the original faces beyond it, those on the far side continue the surface
        let (folds, worst) = rim_folds(&mesh.positions, &topo, &hole.half_edges, &fan(Vec3::new(9.0, 4.0, -0.3)));
        assert_eq!(folds, 2, "the two edges of the side x = 5 fold (largest {worst:.0}°)");
        assert!(worst > 170.0, "{worst}°");
    }
}
