//! Relief completion (DESIGN §2.2–2.8) on analytic surfaces built here: the fill must carry
//! relief of the right amplitude that lines up with the truth, and add none where there is none.

use meshmend::fill::params::{Mode, Search};
use meshmend::fill::{FillOutcome, FillParams, NoControl, fill_holes};
use meshmend::mesh::generate::{cut_hole, triangular_lattice};
use meshmend::mesh::holes::boundary_loops;
use meshmend::mesh::topology::Topology;
use meshmend::mesh::validate::prepare;
use meshmend::mesh::{Mesh, Vec3};

const CENTER: (f64, f64) = (40.3, 39.6);
const HOLE_RADIUS: f64 = 11.0;

/// Square lattice of domes, period 10, height 1.
fn domes(x: f64, y: f64) -> f64 {
    let (px, py) = ((x / 10.0).fract() - 0.5, (y / 10.0).fract() - 0.5);
    let d = (px * px + py * py).sqrt() * 10.0;
    if d < 4.0 {
        0.5 * (1.0 + (std::f64::consts::PI * d / 4.0).cos())
    } else {
        0.0
    }
}

/// Parallel ridges along y, period 9, height 1.
fn ridges(x: f64, _y: f64) -> f64 {
    0.5 * (1.0 + (2.0 * std::f64::consts::PI * x / 9.0).cos())
}

fn surface(h: fn(f64, f64) -> f64) -> (Mesh, Mesh) {
    let mut truth = triangular_lattice(80.0, 80.0, 1.0);
    for p in &mut truth.positions {
        p.z = h(p.x, p.y);
    }
    let input = cut_hole(&truth, Vec3::new(CENTER.0, CENTER.1, 0.0), HOLE_RADIUS);
    (truth, input)
}

fn fill(input: &Mesh, mode: Mode, search: Search) -> FillOutcome {
    fill_with(
        input,
        &FillParams {
            mode,
            search,
            ..FillParams::default()
        },
    )
}

fn fill_with(input: &Mesh, params: &FillParams) -> FillOutcome {
    let prepared = prepare(input.clone()).expect("valid mesh");
    fill_holes(&prepared, params, &NoControl).expect("fill succeeds")
}

/// (RMS of the fill's centred relief, RMS of the truth's at the same points, correlation),
/// over the new vertices in the hole's core (away from the anchored boundary).
fn relief_stats(input: &Mesh, out: &Mesh, h: fn(f64, f64) -> f64) -> (f64, f64, f64) {
    relief_stats_around(input, out, h, CENTER, HOLE_RADIUS)
}

/// [`relief_stats`] for a hole of `radius` around `center`.
fn relief_stats_around(input: &Mesh, out: &Mesh, h: fn(f64, f64) -> f64, center: (f64, f64), radius: f64) -> (f64, f64, f64) {
    let new = &out.positions[input.positions.len()..];
    let core: Vec<&Vec3> = new
        .iter()
        .filter(|p| ((p.x - center.0).powi(2) + (p.y - center.1).powi(2)).sqrt() < radius - 2.0)
        .collect();
    let f: Vec<f64> = core.iter().map(|p| p.z).collect();
    let t: Vec<f64> = core.iter().map(|p| h(p.x, p.y)).collect();
    centred_rms_and_correlation(&f, &t)
}

/// (RMS of the centred fill relief `f`, RMS of the centred truth relief `t`, their
/// correlation), over a core of more than 100 vertices.
fn centred_rms_and_correlation(f: &[f64], t: &[f64]) -> (f64, f64, f64) {
    assert!(f.len() > 100, "core has {} vertices", f.len());
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mf, mt) = (mean(f), mean(t));
    let (mut sff, mut stt, mut sft) = (0.0, 0.0, 0.0);
    for (a, b) in f.iter().zip(t) {
        sff += (a - mf).powi(2);
        stt += (b - mt).powi(2);
        sft += (a - mf) * (b - mt);
    }
    let n = f.len() as f64;
    ((sff / n).sqrt(), (stt / n).sqrt(), sft / (sff.sqrt() * stt.sqrt()).max(1e-300))
}

fn check_closed_and_untouched(input: &Mesh, out: &Mesh) {
    for (a, b) in input.positions.iter().zip(&out.positions) {
        assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits), "original vertex moved");
    }
    assert_eq!(&out.faces[..input.faces.len()], &input.faces[..]);
    let topo = Topology::build(out.positions.len(), &out.faces).expect("oriented manifold");
    assert_eq!(boundary_loops(out, &topo).len(), 1, "only the outer rim stays open");
}

fn check_pattern(h: fn(f64, f64) -> f64, name: &str) {
    let (_truth, input) = surface(h);
    let smooth = fill(&input, Mode::Smooth, Search::Fast);
    assert!(smooth.report.holes[0].rim.is_none(), "{name}: the smooth mode reports no rim");
    let (s_rms, _, s_corr) = relief_stats(&input, &smooth.mesh, h);
    for search in [Search::Fast, Search::Exact] {
        let relief = fill(&input, Mode::Relief, search);
        check_closed_and_untouched(&input, &relief.mesh);
        assert!(relief.report.holes[0].relief, "{name}: relief was synthesized");
        // the rim is no kink against the surface around it, and where it stays much smoother
        // than the surroundings, the sharpening gave it the whole withheld copy
        let rim = relief.report.holes[0].rim.clone().expect("relief mode reports the rim");
        eprintln!(
            "{name} {search:?}: rim {:.1}° against the surroundings' {:.1}° (sharpened {:.2}, {} faired)",
            rim.rim_deg, rim.surroundings_deg, rim.sharpened, rim.faired_edges
        );
        assert!(
            rim.rim_deg <= 1.1 * rim.surroundings_deg && (rim.sharpened == 1.0 || rim.rim_deg >= 0.8 * rim.surroundings_deg),
            "{name} {search:?}: rim {:.1}° against the surroundings' {:.1}°",
            rim.rim_deg,
            rim.surroundings_deg
        );
        let (rms, truth_rms, corr) = relief_stats(&input, &relief.mesh, h);
        eprintln!("{name} {search:?}: rms {rms:.3} (truth {truth_rms:.3}, smooth {s_rms:.3}), corr {corr:.3} (smooth {s_corr:.3})");
        assert!(
            (rms - truth_rms).abs() <= 0.25 * truth_rms,
            "{name} {search:?}: relief RMS {rms:.3} vs truth {truth_rms:.3}"
        );
        assert!(
            corr > s_corr,
            "{name} {search:?}: correlation {corr:.3} not above the smooth fill's {s_corr:.3}"
        );
    }
}

#[test]
fn dome_grid_fill_continues_the_domes() {
    check_pattern(domes, "domes");
}

#[test]
fn ridge_fill_continues_the_ridges() {
    check_pattern(ridges, "ridges");
}

#[test]
fn smooth_control_surface_gains_no_relief() {
    let (_t, input) = surface(|_, _| 0.0);
    let out = fill(&input, Mode::Relief, Search::Fast);
    check_closed_and_untouched(&input, &out.mesh);
    for p in &out.mesh.positions[input.positions.len()..] {
        assert!(p.z.abs() < 1e-6, "flat surface got relief: z = {}", p.z);
    }
}

#[test]
fn relief_output_is_identical_with_1_and_4_threads() {
    let (_t, input) = surface(domes);
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| fill(&input, Mode::Relief, Search::Fast))
    };
    let (a, b) = (run(1), run(4));
    assert_eq!(a.mesh.faces, b.mesh.faces);
    let bits = |m: &Mesh| m.positions.iter().map(|p| p.map(f64::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits(&a.mesh), bits(&b.mesh));
}

/// The synthesis options (most-known-context order, the histogram term off, integrated heights
/// alone or only matched, the loop's relief synthesized) still continue the domes.
#[test]
fn synthesis_options_continue_the_domes() {
    use meshmend::fill::params::{Order, Signature};
    let (_t, input) = surface(domes);
    let smooth = fill(&input, Mode::Smooth, Search::Fast);
    let (_, _, s_corr) = relief_stats(&input, &smooth.mesh, domes);
    let options = [
        FillParams {
            order: Order::Context,
            ..FillParams::default()
        },
        FillParams {
            signature: Signature {
                histogram: 0.0,
                ..Signature::default()
            },
            ..FillParams::default()
        },
        FillParams {
            copy_heights: false,
            height_match: false,
            ..FillParams::default()
        },
        FillParams {
            copy_heights: false,
            ..FillParams::default()
        },
        FillParams {
            loop_relief: meshmend::fill::params::LoopRelief::Synthesized,
            ..FillParams::default()
        },
    ];
    for params in options {
        let out = fill_with(&input, &params);
        check_closed_and_untouched(&input, &out.mesh);
        let (rms, truth_rms, corr) = relief_stats(&input, &out.mesh, domes);
        eprintln!(
            "order {:?}, histogram {}, copy {}, match {}, loop {:?}: rms {rms:.3} (truth {truth_rms:.3}), corr {corr:.3} (smooth {s_corr:.3})",
            params.order, params.signature.histogram, params.copy_heights, params.height_match, params.loop_relief
        );
        assert!(
            (rms - truth_rms).abs() <= 0.25 * truth_rms,
            "relief RMS {rms:.3} vs truth {truth_rms:.3}"
        );
        assert!(corr > s_corr, "correlation {corr:.3} not above the smooth fill's {s_corr:.3}");
    }
}

/// Progress names every stage of a hole as it starts, in pipeline order, so that a long single
/// hole does not sit on one message.
#[test]
fn progress_names_each_stage_of_a_hole() {
    use meshmend::fill::{Control, Stage};
    use std::sync::Mutex;
    struct Record(Mutex<Vec<&'static str>>);
    impl Control for Record {
        fn progress(&self, stage: Stage, _fraction: f64) {
            let mut v = self.0.lock().unwrap();
            if v.last() != Some(&stage.name()) {
                v.push(stage.name());
            }
        }
    }
    let (_t, input) = surface(domes);
    let prepared = prepare(input).expect("valid mesh");
    let ctl = Record(Mutex::new(Vec::new()));
    fill_holes(&prepared, &FillParams::default(), &ctl).expect("fill succeeds");
    let seen = ctl.0.into_inner().unwrap();
    let expected = [
        "select",
        "triangulate",
        "refine",
        "fair",
        "offset",
        "smooth",
        "laplacian",
        "parameterize",
        "synthesize",
        "highpass",
        "reconstruct",
        "heights",
        "relax",
        "seam",
        "coarse_fill",
        "assemble",
    ];
    assert_eq!(seen, expected);
}

/// A hole big enough that its ring holds more exemplars than fast search matches the first
/// ring against exactly (the nearest 4,096 in (u, v)): the domes still continue.
#[test]
fn large_hole_fast_search_continues_the_domes() {
    let (center, radius) = ((70.3, 69.6), 24.0);
    let mut truth = triangular_lattice(140.0, 140.0, 1.0);
    for p in &mut truth.positions {
        p.z = domes(p.x, p.y);
    }
    let input = cut_hole(&truth, Vec3::new(center.0, center.1, 0.0), radius);
    let smooth = fill(&input, Mode::Smooth, Search::Fast);
    let relief = fill(&input, Mode::Relief, Search::Fast);
    check_closed_and_untouched(&input, &relief.mesh);
    let exemplars = relief.report.holes[0].exemplars.expect("relief ran");
    assert!(
        exemplars > 4096,
        "the hole needs more exemplars than the exact ring reads, got {exemplars}"
    );
    let (_, _, s_corr) = relief_stats_around(&input, &smooth.mesh, domes, center, radius);
    let (rms, truth_rms, corr) = relief_stats_around(&input, &relief.mesh, domes, center, radius);
    eprintln!("large hole: {exemplars} exemplars, rms {rms:.3} (truth {truth_rms:.3}), corr {corr:.3} (smooth {s_corr:.3})");
    assert!(
        (rms - truth_rms).abs() <= 0.25 * truth_rms,
        "relief RMS {rms:.3} vs truth {truth_rms:.3}"
    );
    assert!(corr > s_corr, "correlation {corr:.3} not above the smooth fill's {s_corr:.3}");
}

/// Ridges at 35° to x, period 9, height 1: on a saddle, a pattern that crosses both curvature
/// directions.
fn oblique_ridges(x: f64, y: f64) -> f64 {
    let a = 35f64.to_radians();
    ridges(x * a.cos() + y * a.sin(), 0.0)
}

/// The saddle `z = SADDLE_A·((x − 40)² − (y − 40)²)` (Gaussian curvature −4·SADDLE_A² at the
/// hole; slope 0.32 at the lattice's edges): its point and unit normal over (x, y).
const SADDLE_A: f64 = 0.004;
fn saddle(x: f64, y: f64) -> (Vec3, Vec3) {
    let (dx, dy) = (x - 40.0, y - 40.0);
    let n = Vec3::new(-2.0 * SADDLE_A * dx, 2.0 * SADDLE_A * dy, 1.0).normalize();
    (Vec3::new(x, y, SADDLE_A * (dx * dx - dy * dy)), n)
}

/// A point's height along the saddle's normal and the (x, y) of its foot on the saddle (a few
/// fixed-point steps: the relief is small against the curvature radius).
fn saddle_height(p: &Vec3) -> (f64, f64, f64) {
    let (mut x, mut y, mut h) = (p.x, p.y, 0.0);
    for _ in 0..6 {
        let (b, n) = saddle(x, y);
        h = (p - b).dot(&n);
        let foot = p - n * h;
        (x, y) = (foot.x, foot.y);
    }
    (h, x, y)
}

/// On a surface of negative curvature, with relief along the surface normal, the fill's relief
/// (height above the analytic saddle, centred) has the truth's RMS within 25 % and correlates
/// with it better than the smooth fill's; originals stay bit-identical.
#[test]
fn saddle_fill_continues_oblique_ridges() {
    let mut truth = triangular_lattice(80.0, 80.0, 1.0);
    for p in &mut truth.positions {
        let (b, n) = saddle(p.x, p.y);
        *p = b + n * oblique_ridges(p.x, p.y);
    }
    let center = truth.positions.iter().copied().min_by(|a, b| {
        let d = |p: &Vec3| (p.x - CENTER.0).powi(2) + (p.y - CENTER.1).powi(2);
        d(a).total_cmp(&d(b))
    });
    let input = cut_hole(&truth, center.expect("a lattice point"), HOLE_RADIUS);
    let stats = |out: &Mesh| {
        let (mut f, mut t) = (Vec::new(), Vec::new());
        for p in &out.positions[input.positions.len()..] {
            let (h, x, y) = saddle_height(p);
            if ((x - CENTER.0).powi(2) + (y - CENTER.1).powi(2)).sqrt() < HOLE_RADIUS - 2.0 {
                f.push(h);
                t.push(oblique_ridges(x, y));
            }
        }
        centred_rms_and_correlation(&f, &t)
    };
    let (s_rms, _, s_corr) = stats(&fill(&input, Mode::Smooth, Search::Fast).mesh);
    let relief = fill(&input, Mode::Relief, Search::Fast);
    check_closed_and_untouched(&input, &relief.mesh);
    let (rms, truth_rms, corr) = stats(&relief.mesh);
    eprintln!("saddle ridges: rms {rms:.3} (truth {truth_rms:.3}, smooth {s_rms:.3}), corr {corr:.3} (smooth {s_corr:.3})");
    assert!(
        (rms - truth_rms).abs() <= 0.25 * truth_rms,
        "relief RMS {rms:.3} vs truth {truth_rms:.3}"
    );
    assert!(corr > s_corr, "correlation {corr:.3} not above the smooth fill's {s_corr:.3}");
}

/// Ridges at 35° to x with a period of 24 edges, twice the default window: the fill reads the
/// period from the surroundings and spreads its signature samples (fill/scale.rs), and its
/// relief follows the truth more closely than with the samples one edge apart.
#[test]
fn a_pattern_coarser_than_the_window_widens_it() {
    let ridges_24: fn(f64, f64) -> f64 = |x, y| {
        let a = 35f64.to_radians();
        0.5 * (1.0 + (2.0 * std::f64::consts::PI * (x * a.cos() + y * a.sin()) / 24.0).cos())
    };
    let (center, radius) = ((70.3, 69.6), 30.0);
    let mut truth = triangular_lattice(140.0, 140.0, 1.0);
    for p in &mut truth.positions {
        p.z = ridges_24(p.x, p.y);
    }
    let input = cut_hole(&truth, Vec3::new(center.0, center.1, 0.0), radius);
    let stats = |out: &Mesh| relief_stats_around(&input, out, ridges_24, center, radius);
    let auto = fill(&input, Mode::Relief, Search::Fast);
    check_closed_and_untouched(&input, &auto.mesh);
    let spacing = auto.report.holes[0].sample_spacing.expect("relief ran");
    let one_edge = fill_at_one_edge(&input);
    let (rms, truth_rms, corr) = stats(&auto.mesh);
    let (_, _, corr_one) = stats(&one_edge.mesh);
    eprintln!("period 24: spacing {spacing:.2}, rms {rms:.3} (truth {truth_rms:.3}), corr {corr:.3} (spacing 1: {corr_one:.3})");
    assert!(spacing > 1.3, "spacing {spacing:.2} for a 24-edge period");
    assert!(
        (rms - truth_rms).abs() <= 0.25 * truth_rms,
        "relief RMS {rms:.3} vs truth {truth_rms:.3}"
    );
    assert!(corr > corr_one, "correlation {corr:.3} not above spacing 1's {corr_one:.3}");
}

/// The default relief fill with the signature samples one mean edge apart.
fn fill_at_one_edge(input: &Mesh) -> FillOutcome {
    fill_with(
        input,
        &FillParams {
            signature: meshmend::fill::params::Signature {
                spacing: Some(1.0),
                ..Default::default()
            },
            ..FillParams::default()
        },
    )
}

/// A pattern of about one window (domes of period 10 edges) keeps the samples one edge apart:
/// the automatic fill is the `spacing: 1` fill, bit for bit.
#[test]
fn a_pattern_of_one_window_keeps_the_default_spacing() {
    let (_t, input) = surface(domes);
    let auto = fill(&input, Mode::Relief, Search::Fast);
    let one_edge = fill_at_one_edge(&input);
    assert_eq!(auto.report.holes[0].sample_spacing, Some(1.0));
    assert_eq!(auto.mesh.faces, one_edge.mesh.faces);
    let same = auto
        .mesh
        .positions
        .iter()
        .zip(&one_edge.mesh.positions)
        .all(|(a, b)| a.x.to_bits() == b.x.to_bits() && a.y.to_bits() == b.y.to_bits() && a.z.to_bits() == b.z.to_bits());
    assert!(
        same && auto.mesh.positions.len() == one_edge.mesh.positions.len(),
        "the fills differ"
    );
}

/// `smoothing.method: auto` reads the surroundings: broadband relief (bumps and dents of many
/// sizes at irregular places, as a scan has) gets the explicit smoothing, a pattern of one
/// window the implicit one; each automatic fill equals, bit for bit, the fill with that method
/// set by hand.
#[test]
fn auto_smoothing_is_explicit_for_broadband_relief_and_implicit_for_a_pattern() {
    use meshmend::fill::params::{Smoothing, SmoothingMethod};
    let bumps = meshmend::mesh::generate::scattered_bumps(2024, 40, 80.0, 5.0, 14.0);
    let mut broadband = triangular_lattice(80.0, 80.0, 1.0);
    for p in &mut broadband.positions {
        p.z = bumps(p.x, p.y);
    }
    let broadband = cut_hole(&broadband, Vec3::new(CENTER.0, CENTER.1, 0.0), HOLE_RADIUS);
    let (_t, pattern) = surface(domes);
    let with = |input: &Mesh, method: SmoothingMethod| {
        fill_with(
            input,
            &FillParams {
                smoothing: Smoothing {
                    method,
                    ..Smoothing::default()
                },
                ..FillParams::default()
            },
        )
    };
    let bits = |m: &Mesh| {
        m.positions
            .iter()
            .flat_map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
            .collect::<Vec<_>>()
    };
    for (input, expected) in [(&broadband, SmoothingMethod::Explicit), (&pattern, SmoothingMethod::Implicit)] {
        let auto = fill(input, Mode::Relief, Search::Fast);
        check_closed_and_untouched(input, &auto.mesh);
        assert_eq!(auto.report.holes[0].coarse_smoothing, Some(expected));
        let forced = with(input, expected);
        assert_eq!(forced.report.holes[0].coarse_smoothing, Some(expected));
        assert!(bits(&auto.mesh) == bits(&forced.mesh), "auto differs from {expected:?}");
    }
}
