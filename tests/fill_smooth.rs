//! Smooth completion (DESIGN §2.4) on analytic surfaces built here.

use meshmend::fill::params::{HoleSelection, Mode};
use meshmend::fill::smooth_fill::{Continuity, SmoothFillParams, smooth_fill};
use meshmend::fill::triangulate::TriangulateParams;
use meshmend::fill::{FillOutcome, FillParams, NoControl, fill_holes};
use meshmend::mesh::generate::{cut_hole, icosphere, triangular_lattice};
use meshmend::mesh::holes::boundary_loops;
use meshmend::mesh::io::{Format, ReadLimits, WriteOptions, read_bytes, write_bytes};
use meshmend::mesh::topology::Topology;
use meshmend::mesh::validate::prepare;
use meshmend::mesh::{Mesh, ScalarKind, Vec3};

fn smooth() -> FillParams {
    FillParams {
        mode: Mode::Smooth,
        ..FillParams::default()
    }
}

fn fill(mesh: &Mesh, params: &FillParams) -> FillOutcome {
    let prepared = prepare(mesh.clone()).expect("valid mesh");
    fill_holes(&prepared, params, &NoControl).expect("fill succeeds")
}

/// Checks the invariants every fill must keep: originals untouched and first, the result an
/// oriented manifold, and `expected_loops` boundary loops left.
fn check_invariants(input: &Mesh, out: &Mesh, expected_loops: usize) {
    assert!(out.positions.len() >= input.positions.len());
    for (a, b) in input.positions.iter().zip(&out.positions) {
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "original vertex moved");
    }
    assert_eq!(&out.faces[..input.faces.len()], &input.faces[..], "original faces changed");
    let topo = Topology::build(out.positions.len(), &out.faces).expect("output is an oriented manifold");
    let loops = boundary_loops(out, &topo);
    assert_eq!(loops.len(), expected_loops, "boundary loops left");
    for p in &out.positions {
        assert!(p.iter().all(|c| c.is_finite()));
    }
}

fn min_angle_deg(m: &Mesh, faces: &[[u32; 3]]) -> Vec<f64> {
    faces
        .iter()
        .map(|f| {
            let p = f.map(|v| m.positions[v as usize]);
            (0..3)
                .map(|i| {
                    let (a, b, c) = (p[i], p[(i + 1) % 3], p[(i + 2) % 3]);
                    let (u, v) = (b - a, c - a);
                    u.cross(&v).norm().atan2(u.dot(&v)).to_degrees()
                })
                .fold(180.0, f64::min)
        })
        .collect()
}

fn percentile(mut v: Vec<f64>, q: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn plane_hole_fills_flat_with_well_shaped_triangles() {
    let plane = triangular_lattice(40.0, 40.0, 1.0);
    let input = cut_hole(&plane, Vec3::new(20.3, 19.7, 0.0), 8.0);
    let out = fill(&input, &smooth());
    // the lattice's outer rim stays open
    check_invariants(&input, &out.mesh, 1);
    assert_eq!(out.report.holes.len(), 1);
    let new = &out.mesh.positions[input.positions.len()..];
    assert!(new.len() > 100, "the hole needs interior vertices, got {}", new.len());
    for p in new {
        assert!(p.z.abs() < 1e-9, "fill leaves the plane: z = {}", p.z);
    }
    let fill_faces = &out.mesh.faces[input.faces.len()..];
    let angles = min_angle_deg(&out.mesh, fill_faces);
    let p5 = percentile(angles.clone(), 0.05);
    assert!(p5 > 25.0, "5th-percentile minimum angle {p5:.1}°");
    // density matches the surroundings
    let mean_fill_edge = {
        let sub = Mesh::new(out.mesh.positions.clone(), fill_faces.to_vec());
        sub.mean_edge_length()
    };
    assert!((0.7..1.4).contains(&mean_fill_edge), "fill edge length {mean_fill_edge}");
}

/// A scan stored as `float` comes back as `float`: the reader notes the stored type, the fill's
/// output keeps the note, and the PLY writer rounds the new vertices to f32 (the originals are
/// f32 values already, so they stay bit-identical); a mesh with f64 coordinates keeps the
/// fill's full precision in `double`.
#[test]
fn a_float_scan_is_written_back_as_float() {
    let is_f32 = |c: f64| (c as f32 as f64).to_bits() == c.to_bits();
    let wavy = |p: Vec3| Vec3::new(p.x, p.y, 0.3 * (0.7 * p.x).sin() * (0.5 * p.y).cos());
    let mut double = cut_hole(&triangular_lattice(40.0, 40.0, 1.0), Vec3::new(20.3, 19.7, 0.0), 8.0);
    double.positions = double.positions.iter().map(|&p| wavy(p)).collect();
    assert!(double.positions.iter().flat_map(|p| p.iter().copied()).any(|c| !is_f32(c)));
    let mut float = double.clone();
    float.positions = float.positions.iter().map(|p| p.map(|c| c as f32 as f64)).collect();
    let ply = |m: &Mesh| write_bytes(m, Format::Ply, &WriteOptions::default()).expect("writable");
    let header = |bytes: &[u8]| {
        let end = bytes.windows(10).position(|w| w == b"end_header").expect("a PLY header");
        String::from_utf8_lossy(&bytes[..end]).into_owned()
    };
    // through a file, as a scan arrives: the reader notes `float`
    let float = read_bytes(&ply(&float), Some(Format::Ply), &ReadLimits::default()).expect("readable");
    assert_eq!(float.coordinates, Some(ScalarKind::F32));
    for mode in [Mode::Smooth, Mode::Relief] {
        let params = FillParams {
            mode,
            ..FillParams::default()
        };
        let out = fill(&float, &params).mesh;
        check_invariants(&float, &out, 1);
        let n = float.positions.len();
        assert!(out.positions[n..].iter().flat_map(|p| p.iter().copied()).any(|c| !is_f32(c)));
        let bytes = ply(&out);
        assert!(header(&bytes).contains("property float x"), "{mode:?}: {}", header(&bytes));
        let back = read_bytes(&bytes, Some(Format::Ply), &ReadLimits::default()).expect("readable");
        check_invariants(&float, &back, 1);
        for (a, b) in out.positions[n..].iter().zip(&back.positions[n..]) {
            assert_eq!(a.map(|c| c as f32 as f64), *b, "{mode:?}: new vertices rounded to the nearest f32");
        }
        let out = fill(&double, &params).mesh;
        assert!(header(&ply(&out)).contains("property double x"), "{mode:?}: {}", header(&ply(&out)));
    }
}

#[test]
fn sphere_hole_fills_near_the_sphere() {
    let r = 10.0;
    let sphere = icosphere(r, 4);
    let input = cut_hole(&sphere, Vec3::new(0.0, 0.0, r), 3.5);
    let out = fill(&input, &smooth());
    check_invariants(&input, &out.mesh, 0);
    let new = &out.mesh.positions[input.positions.len()..];
    assert!(!new.is_empty());
    for p in new {
        let err = (p.norm() - r).abs() / r;
        assert!(err < 0.01, "fill vertex off the sphere by {:.3}%", err * 100.0);
    }
}

#[test]
fn three_vertex_loop_gets_one_triangle() {
    // a tetrahedron missing one face
    let m = Mesh::new(
        vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
        ],
        vec![[0, 2, 1], [0, 1, 3], [1, 2, 3]],
    );
    let params = FillParams {
        holes: HoleSelection::Loops(vec![0]),
        ..smooth()
    };
    let out = fill(&m, &params);
    check_invariants(&m, &out.mesh, 0);
    assert_eq!(out.mesh.faces.len(), 4);
}

#[test]
fn saddle_hole_fills_close_to_the_saddle() {
    let mut plane = triangular_lattice(30.0, 30.0, 0.75);
    for p in &mut plane.positions {
        let (x, y) = (p.x - 15.0, p.y - 15.0);
        p.z = (x * x - y * y) / 30.0;
    }
    let input = cut_hole(&plane, Vec3::new(15.0, 15.0, 0.0), 6.0);
    let out = fill(&input, &smooth());
    check_invariants(&input, &out.mesh, 1);
    let mut worst: f64 = 0.0;
    for p in &out.mesh.positions[input.positions.len()..] {
        let (x, y) = (p.x - 15.0, p.y - 15.0);
        worst = worst.max((p.z - (x * x - y * y) / 30.0).abs());
    }
    // a saddle is (nearly) biharmonic: the fair fill reproduces it closely
    assert!(worst < 0.05, "max deviation from the saddle {worst}");
}

#[test]
fn several_holes_and_threads_give_identical_output() {
    let plane = triangular_lattice(60.0, 40.0, 1.0);
    let mut input = cut_hole(&plane, Vec3::new(12.0, 20.0, 0.0), 5.0);
    input = cut_hole(&input, Vec3::new(32.0, 20.0, 0.0), 6.5);
    input = cut_hole(&input, Vec3::new(50.0, 18.0, 0.0), 4.0);
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| fill(&input, &smooth()))
    };
    let a = run(1);
    let b = run(4);
    assert_eq!(a.report.holes.len(), 3);
    check_invariants(&input, &a.mesh, 1);
    assert_eq!(a.mesh.faces, b.mesh.faces);
    let bits = |m: &Mesh| m.positions.iter().map(|p| p.map(f64::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits(&a.mesh), bits(&b.mesh));
}

#[test]
fn large_loop_fills_without_cubic_search() {
    // ~1,300 boundary edges: split into pieces before the dynamic program
    let plane = triangular_lattice(600.0, 600.0, 1.0);
    let input = cut_hole(&plane, Vec3::new(300.0, 300.0, 0.0), 200.0);
    let prepared = prepare(input.clone()).unwrap();
    let loops = boundary_loops(&prepared.mesh, &prepared.topology);
    let big = loops.iter().map(|l| l.boundary_edges).min().unwrap();
    assert!(big > 1000, "hole loop has {big} edges");
    let out = fill(&input, &smooth());
    check_invariants(&input, &out.mesh, 1);
    for p in &out.mesh.positions[input.positions.len()..] {
        assert!(p.z.abs() < 1e-6);
    }
}

#[test]
fn narrow_hole_with_bridging_edges_fills_manifold() {
    // A U-shaped hole around a two-cell peninsula: the peninsula's cross edges join two
    // vertices of the same loop (bridges). Using one as a fill diagonal would make it
    // non-manifold.
    use meshmend::mesh::generate::{compact, square_grid};
    let (nx, ny) = (6usize, 6usize);
    let grid = square_grid(nx, ny, 1.0);
    let removed = [(1, 1), (1, 2), (1, 3), (3, 1), (3, 2), (3, 3), (2, 1)];
    let faces: Vec<[u32; 3]> = grid
        .faces
        .iter()
        .enumerate()
        .filter(|(f, _)| {
            let cell = f / 2;
            !removed.contains(&(cell % nx, cell / nx))
        })
        .map(|(_, f)| *f)
        .collect();
    let input = compact(&grid, faces);
    for mode in [Mode::Smooth, Mode::Relief] {
        let out = fill(
            &input,
            &FillParams {
                mode,
                ..FillParams::default()
            },
        );
        check_invariants(&input, &out.mesh, 1);
        assert!(
            out.report.holes[0].notes.iter().any(|w| w.contains("bridge")),
            "{:?}",
            out.report.holes[0].notes
        );
    }
}

#[test]
fn zero_width_crack_longer_than_the_dynamic_program_fills() {
    // A slit of 130 cells whose two sides are duplicate vertices (a seam in a scan): a loop of
    // 260 edges of zero width. Splitting must still make progress, and the fill must close it.
    use meshmend::mesh::generate::square_grid;
    let (nx, ny, row, from, to) = (140usize, 4usize, 2usize, 5usize, 135usize);
    let mut m = square_grid(nx, ny, 1.0);
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    // duplicate the slit's interior vertices for the faces above it
    let mut twin = std::collections::HashMap::new();
    for i in from + 1..to {
        let p = m.positions[id(i, row) as usize];
        m.positions.push(p);
        twin.insert(id(i, row), (m.positions.len() - 1) as u32);
    }
    for (f, face) in m.faces.iter_mut().enumerate() {
        let cell_row = (f / 2) / nx;
        if cell_row == row {
            for v in face.iter_mut() {
                if let Some(&t) = twin.get(v) {
                    *v = t;
                }
            }
        }
    }
    let input = m;
    for mode in [Mode::Smooth, Mode::Relief] {
        let out = fill(
            &input,
            &FillParams {
                mode,
                holes: HoleSelection::MaxBoundaryEdges(1000),
                ..FillParams::default()
            },
        );
        assert!(out.report.failed.is_empty(), "{:?}", out.report.failed);
        check_invariants(&input, &out.mesh, 1);
    }
}

/// A cancel that arrives while a hole is being filled (after the fill's own checks before the
/// holes) stops it inside the smooth fill's stages, not only between holes.
#[test]
fn cancel_during_a_hole_stops_the_smooth_fill() {
    use meshmend::fill::{Control, FillError};
    use std::sync::atomic::{AtomicUsize, Ordering};
    struct CancelAfter(AtomicUsize, usize);
    impl Control for CancelAfter {
        fn is_canceled(&self) -> bool {
            self.0.fetch_add(1, Ordering::Relaxed) >= self.1
        }
    }
    let plane = triangular_lattice(30.0, 30.0, 1.0);
    let input = cut_hole(&plane, Vec3::new(15.0, 13.0, 0.0), 6.0);
    let prepared = prepare(input).expect("valid mesh");
    // two checks pass (before the holes, before this hole); the third is inside the hole
    let ctl = CancelAfter(AtomicUsize::new(0), 2);
    let result = fill_holes(&prepared, &smooth(), &ctl);
    assert!(
        matches!(result, Err(FillError::Canceled)),
        "{:?}",
        result.map(|o| o.report.holes.len())
    );
    assert!(ctl.0.load(Ordering::Relaxed) > 2, "the hole's own stages checked for cancel");
}

/// A lattice bent around the y axis into a cylinder of radius `r` (apex along +z).
fn cylinder(r: f64) -> Mesh {
    cylinder_lattice(r, 0.75)
}

/// [`cylinder`] with lattice edge `edge`.
fn cylinder_lattice(r: f64, edge: f64) -> Mesh {
    let mut m = triangular_lattice(40.0, 30.0, edge);
    for p in &mut m.positions {
        let a = (p.x - 20.0) / r;
        *p = Vec3::new(r * a.sin(), p.y - 15.0, r * a.cos());
    }
    m
}

/// Fill vertices' RMS distance from the cylinder of radius `r` around the y axis.
fn cylinder_rms(out: &Mesh, n_input: usize, r: f64) -> f64 {
    let new = &out.positions[n_input..];
    (new.iter().map(|p| (p.x.hypot(p.z) - r).powi(2)).sum::<f64>() / new.len() as f64).sqrt()
}

#[test]
fn curvature_fairing_follows_a_cylinder_closer_than_tangent_fairing() {
    let r = 15.0;
    let input = cut_hole(&cylinder(r), Vec3::new(0.0, 0.0, r), 7.0);
    let tangent = fill(&input, &smooth());
    let curvature = fill(
        &input,
        &FillParams {
            fairing_continuity: 2,
            ..smooth()
        },
    );
    for out in [&tangent, &curvature] {
        check_invariants(&input, &out.mesh, 1);
    }
    let n = input.positions.len();
    let (e1, e2) = (cylinder_rms(&tangent.mesh, n, r), cylinder_rms(&curvature.mesh, n, r));
    // Δ² cannot reproduce the cylinder's constant curvature across the hole (the fill sags
    // toward the chord); Δ³ continues the rim's curvature.
    assert!(e2 < 0.5 * e1, "RMS off the cylinder: tangent {e1:.4}, curvature {e2:.4}");
    assert!(e2 < 0.005 * r, "curvature-continuous fill off the cylinder by {e2:.4}");
}

#[test]
fn curvature_fairing_keeps_a_plane_flat_and_a_sphere_round() {
    let plane = triangular_lattice(40.0, 40.0, 1.0);
    let input = cut_hole(&plane, Vec3::new(20.3, 19.7, 0.0), 8.0);
    let out = fill(
        &input,
        &FillParams {
            fairing_continuity: 2,
            ..smooth()
        },
    );
    check_invariants(&input, &out.mesh, 1);
    for p in &out.mesh.positions[input.positions.len()..] {
        assert!(p.z.abs() < 1e-9, "fill leaves the plane: z = {}", p.z);
    }
    let r = 10.0;
    let input = cut_hole(&icosphere(r, 4), Vec3::new(0.0, 0.0, r), 3.5);
    let out = fill(
        &input,
        &FillParams {
            fairing_continuity: 2,
            ..smooth()
        },
    );
    check_invariants(&input, &out.mesh, 0);
    for p in &out.mesh.positions[input.positions.len()..] {
        let err = (p.norm() - r).abs() / r;
        assert!(err < 0.01, "fill vertex off the sphere by {:.3}%", err * 100.0);
    }
}

#[test]
fn fairing_continuity_outside_one_and_two_is_rejected() {
    for bad in ["0", "3"] {
        let e = FillParams::from_json(&format!(r#"{{"fairing_continuity": {bad}}}"#)).expect_err("rejected");
        assert_eq!(e.field, "fairing_continuity", "{e}");
    }
    assert_eq!(
        FillParams::from_json(r#"{"fairing_continuity": 2}"#)
            .expect("accepted")
            .fairing_continuity,
        2
    );
}

/// A hole of radius `hole` at the apex of the cylinder of radius `r` (lattice edge `edge`):
/// the input, and a function filling its loop with `smooth_fill` under given parameters that
/// returns the fill's RMS distance from the cylinder and its notes. Asserts that the loop
/// has more than `min_edges` edges.
fn cylinder_hole(r: f64, edge: f64, hole: f64, min_edges: usize) -> (Mesh, impl Fn(&SmoothFillParams) -> (f64, Vec<String>)) {
    let input = cut_hole(&cylinder_lattice(r, edge), Vec3::new(0.0, 0.0, r), hole);
    let prepared = prepare(input.clone()).expect("valid mesh");
    let loops = boundary_loops(&prepared.mesh, &prepared.topology);
    let l = loops.into_iter().min_by(|a, b| a.area.total_cmp(&b.area)).expect("the hole's loop");
    assert!(l.boundary_edges > min_edges, "loop of {} edges", l.boundary_edges);
    let fill_loop = move |params: &SmoothFillParams| {
        let patch = smooth_fill(
            &prepared.mesh.positions,
            &prepared.topology,
            &l.vertices,
            &l.half_edges,
            params,
            &|| false,
            &|_| {},
        )
        .expect("fill");
        let rms = (patch.new_positions.iter().map(|p| (p.x.hypot(p.z) - r).powi(2)).sum::<f64>() / patch.new_positions.len() as f64).sqrt();
        (rms, patch.notes)
    };
    (input, fill_loop)
}

#[test]
fn tangent_fill_of_a_long_cylinder_loop_keeps_to_the_cylinder() {
    // A loop of more than 96 edges (the relief layout's dynamic-program limit), so the two
    // layouts differ in both ways: one dynamic program without initial flips, against
    // straight splitting chords and planar-Delaunay flips, which cut under the surface.
    let (r, hole) = (15.0, 10.0);
    let (input, fill_loop) = cylinder_hole(r, 0.5, hole, 96);
    let out = fill(&input, &smooth());
    check_invariants(&input, &out.mesh, 1);
    let rms = cylinder_rms(&out.mesh, input.positions.len(), r);
    let (rms_relief_layout, _) = fill_loop(&SmoothFillParams::relief_patch(Continuity::Tangent));
    // A flat patch over the hole would sit up to r − √(r² − hole²) = 3.8 under the cylinder.
    let sag = r - (r * r - hole * hole).sqrt();
    // Measured: 0.045 against the relief layout's 0.100.
    assert!(
        rms < 0.6 * rms_relief_layout,
        "RMS off the cylinder {rms:.4}, relief layout {rms_relief_layout:.4}"
    );
    assert!(
        rms < 0.015 * sag,
        "RMS off the cylinder {rms:.4} against a flat patch's sag {sag:.3}"
    );
}

#[test]
fn curved_splitting_chords_keep_a_big_cylinder_hole_on_the_cylinder() {
    // A loop of more than 256 edges is split by chords before the dynamic program; a straight
    // chord across the cylinder cuts under it, the curved one follows it.
    let (r, hole) = (15.0, 12.0);
    let (_, fill_loop) = cylinder_hole(r, 0.25, hole, 256);
    let rms_with = |curved_chords: bool| {
        let params = SmoothFillParams {
            triangulate: TriangulateParams {
                curved_chords,
                ..TriangulateParams::default()
            },
            ..SmoothFillParams::default()
        };
        let (rms, notes) = fill_loop(&params);
        assert!(notes.iter().any(|w| w.contains("split by")), "the loop is split: {notes:?}");
        rms
    };
    let (curved, straight) = (rms_with(true), rms_with(false));
    // Measured: 0.127 against 0.208. A flat patch would sit up to r − √(r² − hole²) = 6 under.
    let sag = r - (r * r - hole * hole).sqrt();
    assert!(
        curved < 0.75 * straight,
        "RMS off the cylinder: curved chords {curved:.4}, straight {straight:.4}"
    );
    assert!(
        curved < 0.03 * sag,
        "RMS off the cylinder {curved:.4} against a flat patch's sag {sag:.2}"
    );
}

#[test]
fn a_fragment_floating_in_a_hole_keeps_its_rim_open() {
    // A plate with a hole and, inside the hole, a separate 3 × 3 fragment (scan debris). The
    // fragment's rim is its own outer boundary: `holes: auto` fills the hole and leaves the
    // fragment open (against the whole mesh's area its rim read as a hole, and it was capped
    // into a closed pillow).
    let plate = cut_hole(&triangular_lattice(40.0, 40.0, 1.0), Vec3::new(20.3, 19.7, 0.0), 8.0);
    let fragment = triangular_lattice(3.0, 3.0, 1.0);
    let mut positions = plate.positions.clone();
    let n = positions.len() as u32;
    positions.extend(fragment.positions.iter().map(|p| p + Vec3::new(18.8, 18.2, 0.0)));
    let mut faces = plate.faces.clone();
    faces.extend(fragment.faces.iter().map(|f| f.map(|v| v + n)));
    let input = Mesh::new(positions, faces);
    let out = fill(&input, &smooth());
    assert_eq!(out.report.holes.len(), 1, "only the plate's hole is filled");
    // the plate's outer rim and the fragment's rim stay open
    check_invariants(&input, &out.mesh, 2);
    // and the report says the hole held the piece
    let said: Vec<&String> = out.report.warnings.iter().filter(|w| w.contains("separate piece")).collect();
    assert_eq!(said.len(), 1, "{:?}", out.report.warnings);
    // a piece lying beside the plate, not in its hole, is not reported
    let mut positions = plate.positions.clone();
    positions.extend(fragment.positions.iter().map(|p| p + Vec3::new(50.0, 18.2, 0.0)));
    let beside = Mesh::new(positions, input.faces.clone());
    let out = fill(&beside, &smooth());
    assert_eq!(out.report.holes.len(), 1);
    assert!(
        !out.report.warnings.iter().any(|w| w.contains("separate piece")),
        "{:?}",
        out.report.warnings
    );
}
