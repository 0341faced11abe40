//! Fill scaling benchmark on analytic meshes: per-stage times vs hole size, with growth
//! exponents (least-squares slope of log time vs log size).
//!
//! `cargo run --release --example bench_fill [-- --budget SECONDS] [--exact-limit SECONDS] [--quick]`
//!
//! * **smooth**: one round hole of ~50 … 5,000 boundary edges in a flat triangular lattice of
//!   edge 1. The lattice is a square of side 3·r + 20 around the hole (r = hole radius), so the
//!   hole's fan area (π r²) stays below the rest of the mesh's area (the rule that keeps a
//!   hole from being classified "outer"); the hole is selected with `holes.near` anyway.
//! * **relief**: a bumpy lattice, z = cos(2πx/10)·cos(2πy/10) (period 10 edges, amplitude 1),
//!   round holes whose working domain (hole + exemplar ring of the default offset radius)
//!   spans ~2k … 200k vertices; `search: fast` on every size, `search: exact` while a run
//!   stays under `--exact-limit` (default 60 s; a run that reaches it is canceled through
//!   `Control::is_canceled` and larger sizes are skipped).
//! * one **sphere** sanity row (icosphere, smooth and relief).
//!
//! The domain size is estimated: input vertices whose planar distance from the hole's loop is
//! at most the reported offset radius, plus the vertices added (geodesic distance on the bumps
//! is slightly longer than planar, so this overestimates a little). `exemplars` is the
//! report's count of exemplar vertices with a complete signature window.
//!
//! A run is skipped when the fit of the previous sizes predicts it would overrun what is left
//! of `--budget` (default 540 s wall, generation included; the smooth section leaves 40 % of it to the
//! later ones); skipped rows say so.

use std::time::{Duration, Instant};

use meshmend::fill::params::{HoleSelection, Mode, Search};
use meshmend::fill::{Control, FillOutcome, FillParams, NoControl, fill_holes};
use meshmend::mesh::generate::{cut_hole, icosphere, triangular_lattice};
use meshmend::mesh::validate::{Prepared, prepare};
use meshmend::mesh::{Mesh, Vec3};

/// Cancels a fill once its deadline passes (checked by the pipeline between stages and inside
/// the synthesis loop).
struct Deadline(Instant);
impl Control for Deadline {
    fn is_canceled(&self) -> bool {
        Instant::now() >= self.0
    }
}

const SMOOTH_STAGES: [&str; 3] = ["triangulate", "refine", "fair"];
const RELIEF_STAGES: [&str; 13] = [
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
];

/// Least-squares slope of log y vs log x.
fn loglog_slope(pts: &[(f64, f64)]) -> Option<f64> {
    let pts: Vec<(f64, f64)> = pts
        .iter()
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .map(|&(x, y)| (x.ln(), y.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let mx = pts.iter().map(|p| p.0).sum::<f64>() / n;
    let my = pts.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    (sxx > 0.0).then(|| sxy / sxx)
}

/// Predicted time at size `x` from the last two measured points (power law), or None.
fn predict(pts: &[(f64, f64)], x: f64) -> Option<f64> {
    let k = pts.len();
    if k < 2 {
        return None;
    }
    let slope = loglog_slope(&pts[k - 2..])?.max(1.0);
    let (x0, y0) = pts[k - 1];
    Some(y0 * (x / x0).powf(slope))
}

/// Seconds spent in stage `name` over all holes; NaN (printed "-") when the stage did not run.
fn stage(out: &FillOutcome, name: &str) -> f64 {
    let mut times = out
        .report
        .holes
        .iter()
        .flat_map(|h| &h.stage_times)
        .filter(|s| s.stage == name)
        .peekable();
    if times.peek().is_none() {
        return f64::NAN;
    }
    times.map(|s| s.seconds).sum()
}

struct Args {
    budget: f64,
    exact_limit: f64,
    quick: bool,
}

fn parse_args() -> Args {
    let mut a = Args {
        budget: 540.0,
        exact_limit: 60.0,
        quick: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(s) = it.next() {
        match s.as_str() {
            "--budget" => a.budget = it.next().and_then(|v| v.parse().ok()).expect("--budget SECONDS"),
            "--exact-limit" => a.exact_limit = it.next().and_then(|v| v.parse().ok()).expect("--exact-limit SECONDS"),
            "--quick" => a.quick = true,
            other => panic!("unknown argument {other:?} (--budget S, --exact-limit S, --quick)"),
        }
    }
    a
}

/// A lattice of edge 1, side `side`, centred on the origin, heights from `z`, with a round hole of
/// radius `r` at the origin.
fn holed_lattice(side: f64, r: f64, z: impl Fn(f64, f64) -> f64) -> Mesh {
    let mut m = triangular_lattice(side, side, 1.0);
    let (cx, cy) = (0.5 * side, 0.5 * side);
    for p in &mut m.positions {
        p.x -= cx;
        p.y -= cy;
        p.z = z(p.x, p.y);
    }
    cut_hole(&m, Vec3::new(0.0, 0.0, z(0.0, 0.0)), r)
}

fn params(mode: Mode, search: Search, near: Vec3) -> FillParams {
    FillParams {
        mode,
        search,
        holes: HoleSelection::Near(vec![[near.x, near.y, near.z]]),
        ..FillParams::default()
    }
}

/// Estimated working-domain vertices: input vertices within the offset radius (planar) of the
/// loop, plus the vertices added.
fn domain_estimate(prep: &Prepared, out: &FillOutcome) -> Option<usize> {
    let h = out.report.holes.first()?;
    let rad = h.offset_radius?;
    let lp = &out.report.loops[h.loop_index];
    let pos = &prep.mesh.positions;
    let c = Vec3::new(lp.centroid[0], lp.centroid[1], 0.0);
    let r_loop = lp
        .vertices
        .iter()
        .map(|&v| {
            let p = pos[v as usize];
            (Vec3::new(p.x, p.y, 0.0) - c).norm()
        })
        .sum::<f64>()
        / lp.vertices.len() as f64;
    let ring = pos
        .iter()
        .filter(|p| {
            let d = (Vec3::new(p.x, p.y, 0.0) - c).norm() - r_loop;
            d >= -0.5 && d <= rad
        })
        .count();
    Some(ring + h.vertices_added)
}

struct Row {
    label: String,
    edges: usize,
    added: usize,
    domain: Option<usize>,
    exemplars: Option<usize>,
    stages: Vec<f64>,
    total: f64,
    note: String,
}

impl Row {
    /// A size without results (skipped, or its fill failed), with the reason.
    fn not_run(label: String, edges: usize, note: String) -> Row {
        Row {
            label,
            edges,
            added: 0,
            domain: None,
            exemplars: None,
            stages: vec![],
            total: 0.0,
            note,
        }
    }
}

fn print_table(title: &str, stages: &[&str], rows: &[Row], relief: bool) {
    println!("\n### {title}\n");
    let mut head = vec!["case".to_string(), "bnd edges".into(), "verts added".into()];
    if relief {
        head.push("≈domain".into());
        head.push("exemplars".into());
    }
    head.extend(stages.iter().map(|s| format!("{s} s")));
    head.push("total s".into());
    head.push("note".into());
    println!("| {} |", head.join(" | "));
    println!("|{}|", head.iter().map(|_| "---").collect::<Vec<_>>().join("|"));
    for r in rows {
        let count = |n: usize| if r.stages.is_empty() { "-".to_string() } else { n.to_string() };
        let mut cells = vec![r.label.clone(), count(r.edges), count(r.added)];
        if relief {
            cells.push(r.domain.map_or("-".into(), |d| d.to_string()));
            cells.push(r.exemplars.map_or("-".into(), |d| d.to_string()));
        }
        if r.stages.is_empty() {
            cells.extend(stages.iter().map(|_| "-".to_string()));
            cells.push("-".into());
        } else {
            cells.extend(
                r.stages
                    .iter()
                    .map(|s| if s.is_nan() { "-".to_string() } else { format!("{s:.3}") }),
            );
            cells.push(format!("{:.3}", r.total));
        }
        cells.push(r.note.clone());
        println!("| {} |", cells.join(" | "));
    }
}

fn exponents(what: &str, rows: &[Row], size: impl Fn(&Row) -> Option<f64>, label: &str) {
    let ok: Vec<&Row> = rows.iter().filter(|r| !r.stages.is_empty()).collect();
    let fmt = |s: Option<f64>| s.map_or("n/a".to_string(), |v| format!("{v:.2}"));
    let total: Vec<(f64, f64)> = ok.iter().filter_map(|r| Some((size(r)?, r.total))).collect();
    println!("- {what}: total time ∝ {label}^{} (n = {})", fmt(loglog_slope(&total)), total.len());
}

fn stage_exponents(rows: &[Row], stages: &[&str], size: impl Fn(&Row) -> Option<f64>, label: &str) {
    let ok: Vec<&Row> = rows.iter().filter(|r| !r.stages.is_empty()).collect();
    let parts: Vec<String> = stages
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let pts: Vec<(f64, f64)> = ok
                .iter()
                .filter_map(|r| Some((size(r)?, r.stages[i])))
                .filter(|p| p.1 > 1e-4 && p.1.is_finite())
                .collect();
            format!("{s} {}", loglog_slope(&pts).map_or("n/a".into(), |v| format!("{v:.2}")))
        })
        .collect();
    println!("- per stage vs {label} (stages > 0.1 ms only): {}", parts.join(", "));
}

fn main() {
    let args = parse_args();
    // As the CLI and the service run (src/main.rs): faer's own threads only contend with the
    // pipeline's rayon work, and GMRES's many two-column solves lose most to thread hand-offs.
    faer::set_global_parallelism(faer::Par::Seq);
    let t_start = Instant::now();
    let left = |t: &Instant| args.budget - t.elapsed().as_secs_f64();
    println!(
        "# meshmend fill scaling (release; {} threads; budget {} s)",
        rayon::current_num_threads(),
        args.budget
    );

    // ---- smooth: flat lattice -----------------------------------------------------------------
    // A round hole of radius r in this lattice has ≈ 7.05·r boundary edges (141 at r = 20).
    let targets: &[usize] = if args.quick {
        &[50, 100, 200, 500]
    } else {
        &[50, 100, 200, 500, 1000, 2000, 5000]
    };
    let mut rows = Vec::new();
    let mut fit: Vec<(f64, f64)> = Vec::new(); // (target edges, wall of build + fill)
    for &n in targets {
        let r = n as f64 / 7.05;
        let side = 3.0 * r + 20.0;
        if let Some(p) = predict(&fit, n as f64) {
            // keep 40 % of the budget for the relief and sphere sections
            if p > left(&t_start) - 0.4 * args.budget {
                rows.push(Row::not_run(
                    format!("r={r:.0}"),
                    n,
                    format!("skipped: predicted {p:.0} s > budget left"),
                ));
                continue;
            }
        }
        let t = Instant::now();
        let mesh = holed_lattice(side, r, |_, _| 0.0);
        let prep = prepare(mesh).expect("prepare");
        let gen_s = t.elapsed().as_secs_f64();
        let out = fill_holes(&prep, &params(Mode::Smooth, Search::Fast, Vec3::new(0.0, 0.0, 0.0)), &NoControl).expect("fill");
        let h = &out.report.holes[0];
        let stages: Vec<f64> = SMOOTH_STAGES.iter().map(|s| stage(&out, s)).collect();
        let mut note = format!("mesh {} v, gen {gen_s:.1} s", prep.mesh.positions.len());
        for w in h.warnings.iter().chain(&h.notes) {
            note += &format!("; {w}");
        }
        rows.push(Row {
            label: format!("r={r:.0}"),
            edges: h.boundary_edges,
            added: h.vertices_added,
            domain: None,
            exemplars: None,
            stages,
            total: out.report.seconds,
            note,
        });
        fit.push((n as f64, t.elapsed().as_secs_f64()));
        eprintln!("smooth n={n} done in {:.1} s", t.elapsed().as_secs_f64());
    }
    print_table("smooth mode, flat lattice (edge 1), one round hole", &SMOOTH_STAGES, &rows, false);
    println!();
    exponents("smooth", &rows, |r| Some(r.edges as f64), "boundary_edges");
    exponents("smooth", &rows, |r| Some(r.added as f64), "vertices_added");
    stage_exponents(&rows, &SMOOTH_STAGES, |r| Some(r.edges as f64), "boundary_edges");

    // ---- relief: bumpy lattice ----------------------------------------------------------------
    // Domain ≈ 20·r² vertices when the ring holds ~4.5× the hole's area (offset ≈ 1.35·r, at
    // least 2·(window − 1) = 20 edges).
    let bumps = |x: f64, y: f64| (std::f64::consts::TAU * x / 10.0).cos() * (std::f64::consts::TAU * y / 10.0).cos();
    let domains: &[f64] = if args.quick {
        &[2e3, 5e3, 1e4]
    } else {
        &[2e3, 5e3, 1e4, 2e4, 5e4, 1e5, 2e5]
    };
    let mut fast_rows = Vec::new();
    let mut exact_rows = Vec::new();
    let mut fast_fit: Vec<(f64, f64)> = Vec::new();
    let mut exact_fit: Vec<(f64, f64)> = Vec::new();
    let mut exact_on = true;
    for &d in domains {
        let r = (d / 20.0).sqrt().max(8.0);
        let offset_guess = (1.35 * r).max(20.0);
        let side = 2.0 * (r + offset_guess) * 1.15 + 30.0;
        let label = format!("r={r:.0}");
        if let Some(p) = predict(&fast_fit, d)
            && p > left(&t_start) - 30.0
        {
            fast_rows.push(Row::not_run(label.clone(), 0, format!("skipped: predicted {p:.0} s > budget left")));
            continue;
        }
        let t = Instant::now();
        let mesh = holed_lattice(side, r, bumps);
        let prep = prepare(mesh).expect("prepare");
        let gen_s = t.elapsed().as_secs_f64();
        let centre = Vec3::new(0.0, 0.0, bumps(0.0, 0.0));
        for search in [Search::Fast, Search::Exact] {
            let exact = search == Search::Exact;
            if exact && !exact_on {
                exact_rows.push(Row::not_run(
                    label.clone(),
                    0,
                    "skipped: a smaller size reached the exact limit".to_string(),
                ));
                continue;
            }
            if exact
                && let Some(p) = predict(&exact_fit, d)
                && (p > args.exact_limit || p > left(&t_start) - 30.0)
            {
                exact_on = false;
                exact_rows.push(Row::not_run(
                    label.clone(),
                    0,
                    format!("skipped: predicted {p:.0} s ≥ {} s limit or budget", args.exact_limit),
                ));
                continue;
            }
            let limit = if exact { args.exact_limit } else { left(&t_start).max(30.0) };
            let ctl = Deadline(Instant::now() + Duration::from_secs_f64(limit));
            let tf = Instant::now();
            let res = fill_holes(&prep, &params(Mode::Relief, search, centre), &ctl);
            let wall = tf.elapsed().as_secs_f64();
            let rows_ref = if exact { &mut exact_rows } else { &mut fast_rows };
            match res {
                Ok(out) => {
                    let h = &out.report.holes[0];
                    let stages: Vec<f64> = RELIEF_STAGES.iter().map(|s| stage(&out, s)).collect();
                    let dom = domain_estimate(&prep, &out);
                    let mut note = format!(
                        "mesh {} v, gen {gen_s:.1} s, offset {:.1}",
                        prep.mesh.positions.len(),
                        h.offset_radius.unwrap_or(f64::NAN)
                    );
                    if !h.relief {
                        note += "; NO RELIEF (smooth fallback)";
                    }
                    for w in h.warnings.iter().chain(&h.notes) {
                        note += &format!("; {w}");
                    }
                    let x = dom.map_or(d, |v| v as f64);
                    if exact {
                        exact_fit.push((x, wall))
                    } else {
                        fast_fit.push((x, wall))
                    }
                    rows_ref.push(Row {
                        label: label.clone(),
                        edges: h.boundary_edges,
                        added: h.vertices_added,
                        domain: dom,
                        exemplars: h.exemplars,
                        stages,
                        total: out.report.seconds,
                        note,
                    });
                }
                Err(e) => {
                    if exact {
                        exact_on = false;
                    }
                    rows_ref.push(Row::not_run(
                        label.clone(),
                        0,
                        format!("{e} after {wall:.1} s (limit {limit:.0} s)"),
                    ));
                }
            }
            eprintln!("relief {search:?} domain≈{d} done in {wall:.1} s");
        }
    }
    let dom_size = |r: &Row| r.domain.map(|d| d as f64);
    print_table(
        "relief mode, search fast, bumpy lattice (period 10, amplitude 1)",
        &RELIEF_STAGES,
        &fast_rows,
        true,
    );
    println!();
    exponents("relief fast", &fast_rows, dom_size, "domain_vertices");
    exponents("relief fast", &fast_rows, |r| Some(r.edges as f64), "boundary_edges");
    stage_exponents(&fast_rows, &RELIEF_STAGES, dom_size, "domain_vertices");
    print_table(
        &format!("relief mode, search exact (runs limited to {} s)", args.exact_limit),
        &RELIEF_STAGES,
        &exact_rows,
        true,
    );
    println!();
    exponents("relief exact", &exact_rows, dom_size, "domain_vertices");
    exponents("relief exact", &exact_rows, |r| Some(r.edges as f64), "boundary_edges");
    stage_exponents(&exact_rows, &RELIEF_STAGES, dom_size, "domain_vertices");

    // ---- sphere sanity row --------------------------------------------------------------------
    if left(&t_start) > 60.0 {
        let sphere = icosphere(60.0, 6); // 40,962 vertices, mean edge ≈ 1.1
        let top = Vec3::new(0.0, 0.0, 60.0);
        let mesh = cut_hole(&sphere, top, 12.0);
        let prep = prepare(mesh).expect("prepare");
        let mut srows = Vec::new();
        for mode in [Mode::Smooth, Mode::Relief] {
            let out = fill_holes(&prep, &params(mode, Search::Fast, top), &NoControl).expect("fill");
            let h = &out.report.holes[0];
            let stages: Vec<f64> = RELIEF_STAGES.iter().map(|s| stage(&out, s)).collect();
            let mut note = format!("{mode:?}; relief {}", h.relief);
            for w in h.warnings.iter().chain(&h.notes) {
                note += &format!("; {w}");
            }
            srows.push(Row {
                label: "icosphere R60 hole r12".into(),
                edges: h.boundary_edges,
                added: h.vertices_added,
                domain: None,
                exemplars: h.exemplars,
                stages,
                total: out.report.seconds,
                note,
            });
        }
        print_table(
            "sphere sanity (icosphere, 6 subdivisions, smooth then relief)",
            &RELIEF_STAGES,
            &srows,
            true,
        );
    }
    println!("\nwall time of the whole benchmark: {:.1} s", t_start.elapsed().as_secs_f64());
}
