//! Analytic tests for `meshmend::geometry` (DESIGN §2.5–§2.8): cotan Laplacian, sparse solvers,
//! mean-value parameterization, tangent frames, geodesic distances. Meshes are generated here
//! (the icosphere by `mesh::generate`).

use std::f64::consts::PI;

use meshmend::geometry::frames::{jacobian_in_frame, jacobian_world_to_uv, tangent_frames, vertex_normals};
use meshmend::geometry::geodesic::{dijkstra, dijkstra_reached};
use meshmend::geometry::laplacian::{
    cotan_dirichlet_system, cotan_weights, laplacian_coordinates, uniform_laplacian_coordinates, vertex_areas,
};
use meshmend::geometry::parameterize::{ParamError, flipped_triangles, mean_value_unit_square, mean_value_unit_square_with_stats};
use meshmend::geometry::sparse::{SolveError, SpdSolver, lu_solve};
use meshmend::mesh::Vec3;
use meshmend::mesh::topology::Topology;

// ---------------------------------------------------------------------------------------------
// Mesh generators
// ---------------------------------------------------------------------------------------------

struct TestMesh {
    positions: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
}

impl TestMesh {
    fn topo(&self) -> Topology {
        Topology::build(self.positions.len(), &self.faces).expect("generated mesh is manifold")
    }
}

/// Deterministic pseudo-random numbers in [-1, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }
}

/// Plane grid of `nx × ny` cells over `[0, sx] × [0, sy]` in z = 0, faces CCW seen from +z;
/// interior vertices jittered by up to `jitter` cell sizes; diagonals alternate when `alt`.
fn grid(nx: usize, ny: usize, sx: f64, sy: f64, jitter: f64, alt: bool) -> TestMesh {
    let mut rng = Lcg(12345);
    let (hx, hy) = (sx / nx as f64, sy / ny as f64);
    let mut positions = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            let (mut x, mut y) = (i as f64 * hx, j as f64 * hy);
            if i > 0 && i < nx && j > 0 && j < ny {
                x += jitter * hx * rng.next();
                y += jitter * hy * rng.next();
            }
            positions.push(Vec3::new(x, y, 0.0));
        }
    }
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut faces = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if alt && (i + j) % 2 == 1 {
                faces.push([a, b, d]);
                faces.push([b, c, d]);
            } else {
                faces.push([a, b, c]);
                faces.push([a, c, d]);
            }
        }
    }
    TestMesh { positions, faces }
}

/// Icosphere of radius `r` with `subdiv` midpoint subdivisions, faces CCW seen from outside
/// (the library's generator).
fn icosphere(subdiv: usize, r: f64) -> TestMesh {
    let m = meshmend::mesh::generate::icosphere(r, subdiv);
    TestMesh {
        positions: m.positions,
        faces: m.faces,
    }
}

/// Keeps the faces whose three vertices satisfy `keep`, reindexing vertices.
fn submesh(m: &TestMesh, keep: impl Fn(&Vec3) -> bool) -> TestMesh {
    let mut map = vec![u32::MAX; m.positions.len()];
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    for f in &m.faces {
        if f.iter().all(|&v| keep(&m.positions[v as usize])) {
            faces.push(f.map(|v| {
                if map[v as usize] == u32::MAX {
                    map[v as usize] = positions.len() as u32;
                    positions.push(m.positions[v as usize]);
                }
                map[v as usize]
            }));
        }
    }
    TestMesh { positions, faces }
}

/// Disk of radius `r` in z = 0: centre plus `rings` rings, ring k with 6k vertices, zipped
/// together by angle; faces CCW seen from +z. Vertex 0 is the centre; the last ring is the
/// boundary.
fn disk(rings: usize, r: f64) -> TestMesh {
    let mut positions = vec![Vec3::zeros()];
    let mut starts = vec![0usize];
    for k in 1..=rings {
        starts.push(positions.len());
        let n = 6 * k;
        for i in 0..n {
            let a = 2.0 * PI * i as f64 / n as f64;
            let rad = r * k as f64 / rings as f64;
            positions.push(Vec3::new(rad * a.cos(), rad * a.sin(), 0.0));
        }
    }
    let mut faces = Vec::new();
    for k in 1..=rings {
        let (na, nb) = (if k == 1 { 1 } else { 6 * (k - 1) }, 6 * k);
        let (sa, sb) = (starts[k - 1], starts[k]);
        let ang = |i: usize, n: usize| i as f64 / n as f64;
        let (mut i, mut j) = (0usize, 0usize);
        while i < na || j < nb {
            let a_i = (sa + i % na) as u32;
            let b_j = (sb + j % nb) as u32;
            let advance_b = j < nb && (i == na || na == 1 || ang(j + 1, nb) <= ang(i + 1, na));
            if advance_b {
                faces.push([a_i, b_j, (sb + (j + 1) % nb) as u32]);
                j += 1;
            } else {
                faces.push([a_i, b_j, (sa + (i + 1) % na) as u32]);
                i += 1;
            }
            if na == 1 && j == nb {
                break;
            }
        }
    }
    TestMesh { positions, faces }
}

/// Open cylinder patch of radius `r`: angles `[0, span]` (span < 2π, so a disk), heights
/// `[0, h]`, faces CCW seen from outside.
fn cylinder_patch(na: usize, nz: usize, r: f64, span: f64, h: f64) -> TestMesh {
    let mut m = grid(na, nz, span, h, 0.0, true);
    for p in &mut m.positions {
        let (a, z) = (p.x, p.y);
        *p = Vec3::new(r * a.cos(), r * a.sin(), z);
    }
    m
}

fn boundary_loop(topo: &Topology) -> Vec<u32> {
    let h0 = (0..topo.half_edge_count() as u32).find(|&h| topo.is_boundary_he(h)).unwrap();
    let mut out = vec![topo.from(h0)];
    let mut h = topo.next_boundary(h0);
    while h != h0 {
        out.push(topo.from(h));
        h = topo.next_boundary(h);
    }
    out
}

// ---------------------------------------------------------------------------------------------
// Laplacian (DESIGN §2.5)
// ---------------------------------------------------------------------------------------------

#[test]
fn plane_cotan_laplacian_vanishes_at_interior_vertices() {
    for (jitter, alt) in [(0.0, false), (0.3, true), (0.35, false)] {
        let m = grid(12, 9, 3.0, 2.0, jitter, alt);
        let topo = m.topo();
        let d = laplacian_coordinates(&m.positions, &topo);
        let (_, guarded) = cotan_weights(&m.positions, &topo);
        assert_eq!(guarded, 0);
        for v in 0..m.positions.len() as u32 {
            if !topo.is_boundary_vertex(v) {
                // relative to 1/h (the scale of a one-sided δ)
                assert!(d[v as usize].norm() * 0.25 < 1e-12, "vertex {v}: {:?}", d[v as usize]);
            }
        }
        // scale invariance of the weights (libigl's 1e±8 cube test)
        for s in [1e-8, 1e8] {
            let scaled: Vec<Vec3> = m.positions.iter().map(|p| p * s).collect();
            let (w1, _) = cotan_weights(&m.positions, &topo);
            let (w2, _) = cotan_weights(&scaled, &topo);
            for (a, b) in w1.iter().zip(&w2) {
                assert!((a - b).abs() <= 1e-12 * (1.0 + a.abs()));
            }
        }
    }
}

#[test]
fn sphere_laplacian_is_two_over_r_times_normal() {
    let r = 2.0;
    let m = icosphere(4, r);
    let topo = m.topo();
    let d = laplacian_coordinates(&m.positions, &topo);
    let normals = vertex_normals(&m.positions, &topo);
    // The 12 valence-5 vertices of the icosphere carry a known O(1) discretization error
    // (≈ 15 %); every regular (valence-6) vertex must be within 1 %.
    let mut max_rel = 0.0f64;
    let mut max_rel_irregular = 0.0f64;
    let mut mean_rel = 0.0;
    for (i, di) in d.iter().enumerate() {
        let n_out = m.positions[i] / r;
        let rel = (di - n_out * (2.0 / r)).norm() / (2.0 / r);
        if topo.outgoing(i as u32).count() == 6 {
            max_rel = max_rel.max(rel);
        } else {
            max_rel_irregular = max_rel_irregular.max(rel);
        }
        mean_rel += rel;
        // direction matches the (outward) vertex normal
        assert!(di.normalize().dot(&normals[i]) > 0.999, "vertex {i}");
        assert!(normals[i].dot(&n_out) > 0.9999);
    }
    mean_rel /= d.len() as f64;
    assert!(mean_rel < 0.01, "mean relative error {mean_rel}");
    assert!(max_rel < 0.01, "max relative error at valence-6 vertices {max_rel}");
    assert!(
        max_rel_irregular < 0.2,
        "max relative error at valence-5 vertices {max_rel_irregular}"
    );
    // areas sum to the surface area, ≈ 4πr²
    let total: f64 = vertex_areas(&m.positions, &topo).iter().sum();
    assert!((total / (4.0 * PI * r * r) - 1.0).abs() < 0.01);
    // uniform fallback points outward too
    let u = uniform_laplacian_coordinates(&m.positions, &topo);
    assert!(u.iter().zip(&normals).all(|(a, n)| a.dot(n) > 0.0));
}

#[test]
fn degenerate_triangles_are_guarded_not_fatal() {
    // a zero-area triangle and a sliver glued to a normal one
    let positions = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.5, 1.0, 0.0),
        Vec3::new(0.5, 0.0, 0.0),   // on edge 0–1: triangle (0, 3, 1) below is zero-area
        Vec3::new(0.5, -1e-9, 0.0), // sliver
    ];
    let faces = [[0, 1, 2], [1, 0, 3], [0, 4, 1]];
    // faces 1 and 2 both use edge 1→0 … build them as separate meshes
    for f in [vec![faces[0], faces[1]], vec![faces[0], faces[2]]] {
        let topo = Topology::build(positions.len(), &f).unwrap();
        let (w, guarded) = cotan_weights(&positions, &topo);
        assert_eq!(guarded, 1);
        assert!(w.iter().all(|x| x.is_finite() && x.abs() <= 0.5 * 1e3 + 1e-9));
        let d = laplacian_coordinates(&positions, &topo);
        assert!(d.iter().all(|x| x.iter().all(|c| c.is_finite())));
    }
}

fn bumpy_disk() -> TestMesh {
    let mut m = disk(12, 1.0);
    for p in &mut m.positions {
        p.z = 0.08 * (5.0 * p.x).sin() * (4.0 * p.y).cos() + 0.1 * p.x * p.x;
    }
    m
}

#[test]
fn laplacian_round_trip_through_dirichlet_system() {
    let m = bumpy_disk();
    let topo = m.topo();
    let delta = laplacian_coordinates(&m.positions, &topo);
    let is_free: Vec<bool> = (0..m.positions.len() as u32).map(|v| !topo.is_boundary_vertex(v)).collect();
    let sys = cotan_dirichlet_system(&m.positions, &topo, &is_free);
    assert_eq!(sys.guarded, 0);
    assert_eq!(sys.dim(), is_free.iter().filter(|&&f| f).count());
    let solver = sys.solver().expect("SPD");
    // start from garbage at the free vertices, anchors exact
    let mut x: Vec<Vec3> = m
        .positions
        .iter()
        .zip(&is_free)
        .map(|(p, &f)| if f { Vec3::new(7.0, -3.0, 1.0) } else { *p })
        .collect();
    sys.solve_into(&solver, &delta, &mut x).unwrap();
    let max_err = x.iter().zip(&m.positions).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    assert!(max_err < 1e-9, "round trip error {max_err}");
}

// ---------------------------------------------------------------------------------------------
// Sparse solvers
// ---------------------------------------------------------------------------------------------

#[test]
fn spd_solver_solves_known_system() {
    // 1-D Dirichlet Laplacian tridiag(-1, 2, -1) of size n: with rhs = A·x_true.
    let n = 50;
    let mut t = Vec::new();
    for i in 0..n {
        t.push((i, i, 2.0));
        if i + 1 < n {
            t.push((i + 1, i, -1.0));
            t.push((i, i + 1, -1.0)); // full matrix given: upper part is ignored
        }
    }
    let solver = SpdSolver::new(n, &t).unwrap();
    let xt: Vec<Vec3> = (0..n).map(|i| Vec3::new(i as f64, (i as f64).sin(), 1.0)).collect();
    let rhs: Vec<Vec3> = (0..n)
        .map(|i| {
            let mut r = xt[i] * 2.0;
            if i > 0 {
                r -= xt[i - 1];
            }
            if i + 1 < n {
                r -= xt[i + 1];
            }
            r
        })
        .collect();
    let x = solver.solve(&rhs).unwrap();
    for (a, b) in x.iter().zip(&xt) {
        assert!((a - b).norm() < 1e-10);
    }
    // same with lower-only triplets and duplicates summed
    let lower: Vec<_> = t
        .iter()
        .filter(|e| e.0 >= e.1)
        .flat_map(|&(i, j, v)| [(i, j, 0.5 * v), (i, j, 0.5 * v)])
        .collect();
    let s2 = SpdSolver::new(n, &lower).unwrap();
    let flat: Vec<f64> = (0..3).flat_map(|c| rhs.iter().map(move |r| r[c])).collect();
    let x2 = s2.solve_columns(&flat, 3).unwrap();
    for i in 0..n {
        for c in 0..3 {
            assert!((x2[c * n + i] - xt[i][c]).abs() < 1e-10);
        }
    }
    assert!(matches!(solver.solve(&rhs[1..]), Err(SolveError::RhsSize { .. })));
}

#[test]
fn spd_solver_reports_non_spd_and_bad_input() {
    // singular (pure Neumann Laplacian of a path)
    let t = vec![(0, 0, 1.0), (1, 0, -1.0), (1, 1, 2.0), (2, 1, -1.0), (2, 2, 1.0)];
    let e = SpdSolver::new(3, &t);
    assert!(matches!(e, Err(SolveError::NotPositiveDefinite { .. })), "{e:?}");
    // indefinite
    let e = SpdSolver::new(2, &[(0, 0, 1.0), (1, 0, 2.0), (1, 1, 1.0)]);
    assert!(matches!(e, Err(SolveError::NotPositiveDefinite { .. })), "{e:?}");
    // negative diagonal
    assert!(matches!(
        SpdSolver::new(1, &[(0, 0, -1.0)]),
        Err(SolveError::NotPositiveDefinite { .. })
    ));
    // bad index, NaN
    assert!(matches!(SpdSolver::new(2, &[(2, 0, 1.0)]), Err(SolveError::IndexOutOfRange { .. })));
    assert!(matches!(
        SpdSolver::new(1, &[(0, 0, f64::NAN)]),
        Err(SolveError::NonFiniteEntry { .. })
    ));
    // empty column: structurally singular
    assert!(SpdSolver::new(2, &[(0, 0, 1.0)]).is_err());
}

#[test]
fn lu_solves_known_non_symmetric_system() {
    // A = [[4, 1, 0], [2, 5, 1], [0, 3, 6]], X = [[1, -1], [2, 0.5], [3, 2]]
    let t = vec![
        (0, 0, 4.0),
        (0, 1, 1.0),
        (1, 0, 2.0),
        (1, 1, 5.0),
        (1, 2, 1.0),
        (2, 1, 3.0),
        (2, 2, 6.0),
    ];
    let x = [[1.0, 2.0, 3.0], [-1.0, 0.5, 2.0]];
    let mut rhs = vec![0.0; 6];
    for c in 0..2 {
        rhs[c * 3] = 4.0 * x[c][0] + x[c][1];
        rhs[c * 3 + 1] = 2.0 * x[c][0] + 5.0 * x[c][1] + x[c][2];
        rhs[c * 3 + 2] = 3.0 * x[c][1] + 6.0 * x[c][2];
    }
    let sol = lu_solve(3, &t, &rhs, 2).unwrap();
    for c in 0..2 {
        for i in 0..3 {
            assert!((sol[c * 3 + i] - x[c][i]).abs() < 1e-13);
        }
    }
    // a permutation matrix needs pivoting
    let p = lu_solve(2, &[(0, 1, 1.0), (1, 0, 1.0)], &[3.0, 4.0], 1).unwrap();
    assert!((p[0] - 4.0).abs() < 1e-15 && (p[1] - 3.0).abs() < 1e-15);
    // singular: error, not panic
    let s = lu_solve(2, &[(0, 0, 1.0), (0, 1, 2.0), (1, 0, 2.0), (1, 1, 4.0)], &[1.0, 1.0], 1);
    assert!(s.is_err(), "{s:?}");
    assert!(matches!(lu_solve(2, &[(0, 0, 1.0)], &[1.0], 1), Err(SolveError::RhsSize { .. })));
}

// ---------------------------------------------------------------------------------------------
// Mean-value parameterization (DESIGN §2.6)
// ---------------------------------------------------------------------------------------------

/// Checks a unit-square parameterization: no flipped or degenerate triangle, all (u, v) in
/// [0, 1]², the outer loop on the square's boundary, interior vertices strictly inside.
fn check_square_map(name: &str, m: &TestMesh) {
    let topo = m.topo();
    let outer = boundary_loop(&topo);
    let (uv, stats) = mean_value_unit_square_with_stats(&m.positions, &topo, &outer).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(stats.guarded, 0, "{name}");
    assert_eq!(flipped_triangles(&uv, &m.faces), 0, "{name}: flipped or degenerate triangles");
    let on_edge = |t: [f64; 2]| t.iter().any(|&c| c == 0.0 || c == 1.0);
    for (v, t) in uv.iter().enumerate() {
        assert!(t.iter().all(|c| (0.0..=1.0).contains(c)), "{name}: vertex {v} at {t:?}");
        if topo.is_boundary_vertex(v as u32) {
            assert!(on_edge(*t), "{name}: boundary vertex {v} at {t:?} is not on the square's boundary");
        } else {
            assert!(t.iter().all(|&c| c > 0.0 && c < 1.0), "{name}: interior vertex {v} at {t:?}");
        }
    }
    let corner_uv: Vec<[f64; 2]> = stats.corners.iter().map(|&c| uv[c as usize]).collect();
    assert_eq!(corner_uv, vec![[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]], "{name}");
    // the reversed loop gives the same orientation
    let rev: Vec<u32> = outer.iter().rev().copied().collect();
    let uv2 = mean_value_unit_square(&m.positions, &topo, &rev).unwrap();
    assert_eq!(flipped_triangles(&uv2, &m.faces), 0, "{name} (reversed loop)");
}

#[test]
fn mean_value_map_of_disks_has_no_flips() {
    check_square_map("disk", &disk(10, 1.0));
    check_square_map("bumpy disk", &bumpy_disk());
    check_square_map("grid", &grid(15, 10, 3.0, 2.0, 0.0, false));
    check_square_map("jittered grid", &grid(20, 20, 1.0, 1.0, 0.35, true));
    let cap = submesh(&icosphere(3, 1.0), |p| p.z > -0.2);
    check_square_map("spherical cap", &cap);
    check_square_map("cylinder patch", &cylinder_patch(24, 10, 1.0, 1.5 * PI, 2.0));
}

#[test]
fn mean_value_map_reproduces_an_affine_square() {
    // A planar square grid maps (up to the affine boundary) by linear precision of mean-value
    // coordinates: interior vertices land on (x, y).
    let m = grid(8, 8, 1.0, 1.0, 0.3, true);
    let topo = m.topo();
    let outer = boundary_loop(&topo);
    let (uv, stats) = mean_value_unit_square_with_stats(&m.positions, &topo, &outer).unwrap();
    // corners are the grid's corners, so the boundary map is the identity up to a symmetry
    let c0 = m.positions[stats.corners[0] as usize];
    let c1 = m.positions[stats.corners[1] as usize];
    let c3 = m.positions[stats.corners[3] as usize];
    let (ex, ey) = (c1 - c0, c3 - c0);
    for (p, t) in m.positions.iter().zip(&uv) {
        let q = c0 + ex * t[0] + ey * t[1];
        assert!((q - p).norm() < 1e-12, "{p:?} ↦ {t:?}");
    }
}

#[test]
fn mean_value_map_rejects_non_disks() {
    // annulus: the inner loop is another boundary
    let ann = submesh(&disk(8, 1.0), |p| p.norm() > 0.3);
    let topo = ann.topo();
    let h0 = (0..topo.half_edge_count() as u32)
        .filter(|&h| topo.is_boundary_he(h))
        .max_by(|&a, &b| {
            let ra = ann.positions[topo.from(a) as usize].norm();
            let rb = ann.positions[topo.from(b) as usize].norm();
            ra.total_cmp(&rb)
        })
        .unwrap();
    let mut outer = vec![topo.from(h0)];
    let mut h = topo.next_boundary(h0);
    while h != h0 {
        outer.push(topo.from(h));
        h = topo.next_boundary(h);
    }
    let e = mean_value_unit_square(&ann.positions, &topo, &outer);
    assert!(matches!(e, Err(ParamError::OtherBoundary(_))), "{e:?}");
    // a loop that is not a boundary loop
    let d = disk(4, 1.0);
    let topo = d.topo();
    let e = mean_value_unit_square(&d.positions, &topo, &[0, 1, 2, 3]);
    assert!(matches!(e, Err(ParamError::NotBoundaryEdge { .. })), "{e:?}");
    assert!(matches!(
        mean_value_unit_square(&d.positions, &topo, &[1, 2]),
        Err(ParamError::LoopTooShort(2))
    ));
    assert!(matches!(
        mean_value_unit_square(&d.positions, &topo, &[1, 2, 999]),
        Err(ParamError::VertexOutOfRange(999))
    ));
    // a closed sphere has no boundary to map
    let s = icosphere(1, 1.0);
    let topo = s.topo();
    assert!(mean_value_unit_square(&s.positions, &topo, &[0, 1, 2]).is_err());
}

// ---------------------------------------------------------------------------------------------
// Frames (DESIGN §2.6, §2.7)
// ---------------------------------------------------------------------------------------------

fn check_frames(name: &str, m: &TestMesh, uv: &[[f64; 2]]) {
    let topo = m.topo();
    let normals = vertex_normals(&m.positions, &topo);
    let frames = tangent_frames(&m.positions, &topo, uv);
    for (i, f) in frames.iter().enumerate() {
        let err = (f * f.transpose() - nalgebra::Matrix3::identity()).norm();
        assert!(err < 1e-12, "{name}: frame {i} not orthonormal ({err})");
        assert!((f.determinant() - 1.0).abs() < 1e-12, "{name}: det {}", f.determinant());
        let n: Vec3 = f.row(1).transpose();
        assert!((n - normals[i]).norm() < 1e-12, "{name}: N of frame {i}");
        // δ_tan = M·δ_world: the normal maps to the tangent-space y axis, and back
        let d = normals[i] * 0.7 + Vec3::new(0.1, -0.2, 0.3);
        let t = f * d;
        assert!((t.y - d.dot(&normals[i])).abs() < 1e-12);
        assert!((f.transpose() * t - d).norm() < 1e-12);
    }
}

#[test]
fn frames_on_a_plane_follow_the_u_direction() {
    let m = grid(10, 6, 2.0, 1.0, 0.3, true);
    let topo = m.topo();
    // u = x (scaled), v = y
    let uv: Vec<[f64; 2]> = m.positions.iter().map(|p| [p.x / 2.0, p.y]).collect();
    check_frames("plane", &m, &uv);
    let frames = tangent_frames(&m.positions, &topo, &uv);
    let normals = vertex_normals(&m.positions, &topo);
    let jac = jacobian_world_to_uv(&normals, &m.positions, &topo, &uv);
    for (i, f) in frames.iter().enumerate() {
        let (b, n, t): (Vec3, Vec3, Vec3) = (f.row(0).transpose(), f.row(1).transpose(), f.row(2).transpose());
        assert!((n - Vec3::z()).norm() < 1e-12);
        assert!((t - Vec3::x()).norm() < 1e-12, "T at {i}: {t:?}");
        assert!((b - Vec3::y()).norm() < 1e-12, "B = N × T at {i}: {b:?}");
        // linear u, v: exact Jacobian, a world step of 0.1 along T moves u by 0.05
        let jtb = jacobian_in_frame(f, &jac[i]);
        assert!((jtb - nalgebra::Matrix2::new(0.5, 0.0, 0.0, 1.0)).norm() < 1e-12, "{jtb}");
    }
}

#[test]
fn frames_are_orthonormal_on_curved_patches() {
    let cap = submesh(&icosphere(3, 1.0), |p| p.z > -0.2);
    let topo = cap.topo();
    let uv = mean_value_unit_square(&cap.positions, &topo, &boundary_loop(&topo)).unwrap();
    check_frames("cap", &cap, &uv);
    let normals = vertex_normals(&cap.positions, &topo);
    for (p, n) in cap.positions.iter().zip(&normals) {
        assert!(n.dot(&p.normalize()) > 0.99, "cap normals point outward");
    }
    let cyl = cylinder_patch(24, 10, 1.0, 1.5 * PI, 2.0);
    let topo = cyl.topo();
    let uv = mean_value_unit_square(&cyl.positions, &topo, &boundary_loop(&topo)).unwrap();
    check_frames("cylinder", &cyl, &uv);
    // constant u: T falls back to some tangent, still a valid frame
    let flat = vec![[0.5, 0.5]; cyl.positions.len()];
    check_frames("cylinder, constant uv", &cyl, &flat);
}

// ---------------------------------------------------------------------------------------------
// Geodesic distance (DESIGN §2.2)
// ---------------------------------------------------------------------------------------------

#[test]
fn dijkstra_on_a_grid_matches_the_grid_metric() {
    // Unit-spaced grid with diagonals (1,1): edge paths are at least the Euclidean distance and
    // at most the octile-like metric of the available directions, ≤ 1.0824·Euclidean.
    let n = 20;
    let m = grid(n, n, n as f64, n as f64, 0.0, false);
    let topo = m.topo();
    let src = 0u32; // corner (0, 0)
    let d = dijkstra(&m.positions, &topo, &[src], f64::INFINITY);
    for (v, p) in m.positions.iter().enumerate() {
        let e = p.norm();
        let (dx, dy) = (p.x.abs(), p.y.abs());
        // directions available: (1,0), (0,1), (1,1)
        let octile = dx.max(dy) + (2f64.sqrt() - 1.0) * dx.min(dy);
        assert!(d[v] >= e - 1e-12, "vertex {v}: {} < {e}", d[v]);
        assert!(
            d[v] <= octile + 1e-9 && d[v] <= 1.0824 * e + 1e-9,
            "vertex {v}: {} vs {octile}",
            d[v]
        );
        assert!((d[v] - octile).abs() < 1e-9, "here the octile metric is exact");
    }
    // max_distance: reached vertices are exact, the others infinite
    let limited = dijkstra(&m.positions, &topo, &[src], 5.0);
    for v in 0..d.len() {
        if d[v] <= 5.0 {
            assert_eq!(limited[v], d[v]);
        } else {
            assert!(limited[v].is_infinite());
        }
    }
    // the sparse form lists exactly the reached vertices, by index
    let (dist, mut reached) = dijkstra_reached(&m.positions, &topo, &[src], 5.0);
    assert_eq!(dist, limited);
    reached.sort_unstable();
    let finite: Vec<u32> = (0..d.len() as u32).filter(|&v| limited[v as usize].is_finite()).collect();
    assert_eq!(reached, finite);
    assert!(reached.len() < d.len() / 4, "a 5-ball reaches a small part of the grid");
    // multi-source: the minimum of single-source distances; bad sources ignored
    let other = (n * (n + 1) + n) as u32; // corner (n, n)
    let both = dijkstra(&m.positions, &topo, &[src, other, 1_000_000], f64::INFINITY);
    let d2 = dijkstra(&m.positions, &topo, &[other], f64::INFINITY);
    for v in 0..d.len() {
        assert_eq!(both[v], d[v].min(d2[v]));
    }
    // deterministic
    assert_eq!(both, dijkstra(&m.positions, &topo, &[other, src], f64::INFINITY));
}

#[test]
fn dijkstra_on_a_sphere_approximates_great_circles() {
    let r = 1.0;
    let m = icosphere(4, r);
    let topo = m.topo();
    let d = dijkstra(&m.positions, &topo, &[0], f64::INFINITY);
    let p0 = m.positions[0];
    for (v, p) in m.positions.iter().enumerate() {
        let g = r * (p0.dot(p) / (r * r)).clamp(-1.0, 1.0).acos();
        assert!(d[v] >= (p - p0).norm() - 1e-12, "never shorter than the chord");
        assert!(d[v] <= 1.12 * g + 0.05, "vertex {v}: {} vs geodesic {g}", d[v]);
    }
}

#[test]
fn mean_value_map_uses_ear_vertices_as_corners() {
    // A disk with two "ear" triangles glued onto opposite boundary edges: each ear vertex has a
    // single face whose three vertices are all on the outer loop. Mapped onto a straight side
    // it would be a zero-area triangle; as a corner it is fine.
    let mut m = disk(6, 1.0);
    let topo = m.topo();
    let mut ears = Vec::new();
    for target_angle in [0.3f64, 0.3 + PI] {
        let h = (0..topo.half_edge_count() as u32)
            .filter(|&h| topo.is_boundary_he(h))
            .min_by(|&a, &b| {
                let ang = |h: u32| {
                    let p = m.positions[topo.from(h) as usize] + m.positions[topo.to(h) as usize];
                    let d = p.y.atan2(p.x) - target_angle;
                    d.sin().abs() + (1.0 - d.cos())
                };
                ang(a).total_cmp(&ang(b))
            })
            .unwrap();
        let (a, b) = (topo.from(h), topo.to(h));
        let mid = (m.positions[a as usize] + m.positions[b as usize]) * 0.5;
        m.positions.push(mid * 1.15);
        let e = (m.positions.len() - 1) as u32;
        m.faces.push([b, a, e]);
        ears.push(e);
    }
    let topo = m.topo();
    let outer = boundary_loop(&topo);
    let (uv, stats) = mean_value_unit_square_with_stats(&m.positions, &topo, &outer).unwrap();
    for e in &ears {
        assert!(stats.corners.contains(e), "ear {e} not a corner: {:?}", stats.corners);
    }
    assert_eq!(flipped_triangles(&uv, &m.faces), 0);
}

#[test]
fn degenerate_geometry_does_not_break_the_map_or_frames() {
    // collapse one interior vertex onto a neighbour: zero-length edge, zero-area faces
    let mut m = grid(6, 6, 1.0, 1.0, 0.0, true);
    let topo = m.topo();
    let v = 3 * 7 + 3; // interior (3, 3)
    m.positions[v] = m.positions[v + 1];
    let outer = boundary_loop(&topo);
    let (uv, _) = mean_value_unit_square_with_stats(&m.positions, &topo, &outer).unwrap();
    assert!(uv.iter().all(|t| t.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c))));
    let frames = tangent_frames(&m.positions, &topo, &uv);
    assert!(frames.iter().all(|f| (f.determinant() - 1.0).abs() < 1e-9));
    let d = laplacian_coordinates(&m.positions, &topo);
    assert!(d.iter().all(|x| x.iter().all(|c| c.is_finite())));
    let is_free: Vec<bool> = (0..m.positions.len() as u32).map(|v| !topo.is_boundary_vertex(v)).collect();
    let sys = cotan_dirichlet_system(&m.positions, &topo, &is_free);
    assert!(sys.guarded > 0);
    // either a factorization or a clean error — never a panic
    if let Ok(s) = sys.solver() {
        let mut x = m.positions.clone();
        let _ = sys.solve_into(&s, &d, &mut x);
    }
}

/// Timing probe on ≈ 68k vertices (run with `--ignored --nocapture`).
#[test]
#[ignore]
fn perf_large_disk() {
    let mut m = disk(150, 1.0);
    for p in &mut m.positions {
        p.z = 0.05 * (20.0 * p.x).sin() * (17.0 * p.y).cos();
    }
    let t0 = std::time::Instant::now();
    let topo = m.topo();
    let t1 = std::time::Instant::now();
    let delta = laplacian_coordinates(&m.positions, &topo);
    let t2 = std::time::Instant::now();
    let is_free: Vec<bool> = (0..m.positions.len() as u32).map(|v| !topo.is_boundary_vertex(v)).collect();
    let sys = cotan_dirichlet_system(&m.positions, &topo, &is_free);
    let solver = sys.solver().unwrap();
    let mut x = m.positions.clone();
    sys.solve_into(&solver, &delta, &mut x).unwrap();
    let t3 = std::time::Instant::now();
    let uv = mean_value_unit_square(&m.positions, &topo, &boundary_loop(&topo)).unwrap();
    let t4 = std::time::Instant::now();
    let frames = tangent_frames(&m.positions, &topo, &uv);
    let d = dijkstra(&m.positions, &topo, &boundary_loop(&topo), 0.3);
    let t5 = std::time::Instant::now();
    eprintln!(
        "V={} topo {:?} δ {:?} dirichlet {:?} param {:?} frames+dijkstra {:?} ({} {})",
        m.positions.len(),
        t1 - t0,
        t2 - t1,
        t3 - t2,
        t4 - t3,
        t5 - t4,
        frames.len(),
        d.len()
    );
    assert_eq!(flipped_triangles(&uv, &m.faces), 0);
    let err = x.iter().zip(&m.positions).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    assert!(err < 1e-8, "{err}");
}
