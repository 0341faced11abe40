//! The `meshmend` command line: inspect holes, convert formats, fill, serve.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use meshmend::mesh::holes::{DEFAULT_OUTER_AREA_FRACTION, boundary_loops, classify_outer_by_component};
use meshmend::mesh::io::{self, ReadLimits, WriteOptions};
use meshmend::mesh::validate;

#[derive(Parser)]
#[command(name = "meshmend", version, about = "Fill holes in 3D scans, continuing the surrounding relief")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

// `Serve` carries the service's whole configuration; the enum is built once per process.
#[allow(clippy::large_enum_variant)]
#[derive(Subcommand)]
enum Command {
    /// List the boundary loops of a mesh and which are holes.
    Holes {
        /// Mesh to inspect (PLY, OBJ, OFF or STL)
        file: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Convert between formats (by the output's extension).
    Convert {
        /// Mesh to read (PLY, OBJ, OFF or STL)
        input: PathBuf,
        /// File to write; its extension picks the format
        output: PathBuf,
        /// Write text instead of binary where the format has both.
        #[arg(long)]
        ascii: bool,
    },
    /// Fill the holes of a mesh.
    Fill {
        /// Mesh with holes (PLY, OBJ, OFF or STL)
        input: PathBuf,
        /// Output file; its extension picks the format unless the params say otherwise.
        #[arg(short, long)]
        output: PathBuf,
        /// `relief` (default) continues the surrounding relief; `smooth` is the Liepa fill alone.
        #[arg(long)]
        mode: Option<String>,
        /// JSON parameters (DESIGN §3): a file, or the JSON itself when it starts with `{`;
        /// unknown fields are rejected.
        #[arg(long)]
        params: Option<String>,
        /// Print the per-hole report as JSON on stdout.
        #[arg(long)]
        report: bool,
        /// No progress bar.
        #[arg(long, short)]
        quiet: bool,
        /// Write each hole's intermediate meshes here (relief mode): the coarse surface S with its
        /// fill, and the working domain coloured by relief (red convex, blue concave).
        #[arg(long)]
        intermediates: Option<PathBuf>,
    },
    /// Run the HTTP service.
    Serve(meshmend::service::ServeArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    // Our sparse systems are per hole and small (10⁴ unknowns): faer's own threads only
    // contended with the rayon work around them (smooth stage 0.04 s alone, 0.10–0.13 s with
    // faer in parallel, voronoi case). Parallelism comes from holes and synthesis instead.
    faer::set_global_parallelism(faer::Par::Seq);
    let result = match cli.command {
        Command::Holes { file, json } => cmd_holes(&file, json),
        Command::Convert { input, output, ascii } => cmd_convert(&input, &output, ascii),
        Command::Fill {
            input,
            output,
            mode,
            params,
            report,
            quiet,
            intermediates,
        } => cmd_fill(
            &input,
            &output,
            mode.as_deref(),
            params.as_deref(),
            report,
            quiet,
            intermediates.as_deref(),
        ),
        Command::Serve(args) => meshmend::service::serve(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("meshmend: {msg}");
            ExitCode::FAILURE
        }
    }
}

fn cmd_holes(file: &Path, json: bool) -> Result<(), String> {
    let mesh = io::read_path(file, &ReadLimits::default()).map_err(|e| format!("{}: {e}", file.display()))?;
    let prepared = validate::prepare(mesh).map_err(|e| format!("{}: {e}", file.display()))?;
    let mut loops = boundary_loops(&prepared.mesh, &prepared.topology);
    let area = prepared.mesh.area();
    classify_outer_by_component(&prepared.mesh, &mut loops, DEFAULT_OUTER_AREA_FRACTION);
    if json {
        let out = serde_json::json!({
            "vertices": prepared.mesh.vertex_count(),
            "faces": prepared.mesh.face_count(),
            "area": area,
            "warnings": prepared.warnings,
            "loops": loops,
        });
        println!("{}", serde_json::to_string_pretty(&out).expect("serializable"));
    } else {
        for w in &prepared.warnings {
            eprintln!("warning: {w}");
        }
        println!(
            "{} vertices, {} faces, {} boundary loop(s)",
            prepared.mesh.vertex_count(),
            prepared.mesh.face_count(),
            loops.len()
        );
        println!("{:>5} {:>8} {:>12} {:>12}  kind", "loop", "edges", "perimeter", "area");
        for (i, l) in loops.iter().enumerate() {
            let kind = if l.outer { "outer" } else { "hole" };
            println!("{i:>5} {:>8} {:>12.4} {:>12.4}  {kind}", l.boundary_edges, l.perimeter, l.area);
        }
    }
    Ok(())
}

fn cmd_convert(input: &Path, output: &Path, ascii: bool) -> Result<(), String> {
    let mesh = io::read_path(input, &ReadLimits::default()).map_err(|e| format!("{}: {e}", input.display()))?;
    let format = io::Format::from_path(output)
        .ok_or_else(|| format!("{}: unknown output extension (use .ply, .obj, .stl or .off)", output.display()))?;
    io::write_path(&mesh, output, format, &WriteOptions { binary: !ascii }).map_err(|e| format!("{}: {e}", output.display()))
}

/// Progress bar on a terminal (indicatif hides itself when stderr is not a terminal).
struct BarControl {
    bar: Option<indicatif::ProgressBar>,
}

impl meshmend::fill::Control for BarControl {
    fn progress(&self, stage: meshmend::fill::Stage, fraction: f64) {
        if let Some(bar) = &self.bar {
            bar.set_message(stage.name());
            bar.set_position((fraction.clamp(0.0, 1.0) * 1000.0) as u64);
        }
    }
}

fn cmd_fill(
    input: &Path,
    output: &Path,
    mode: Option<&str>,
    params_arg: Option<&str>,
    print_report: bool,
    quiet: bool,
    intermediates: Option<&Path>,
) -> Result<(), String> {
    use meshmend::fill::{FillParams, fill_holes_owned, params::Mode};
    let mut params = match params_arg {
        // inline JSON: a params document is an object, so it starts with `{`, and file names in
        // practice do not
        Some(json) if json.trim_start().starts_with('{') => FillParams::from_json(json).map_err(|e| format!("--params: {e}"))?,
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
            FillParams::from_json(&text).map_err(|e| format!("{path}: {e}"))?
        }
        None => FillParams::default(),
    };
    if let Some(m) = mode {
        params.mode = match m {
            "relief" => Mode::Relief,
            "smooth" => Mode::Smooth,
            other => return Err(format!("--mode: expected `relief` or `smooth`, got `{other}`")),
        };
    }
    if let Some(dir) = intermediates {
        params.debug_intermediates = true;
        // before the fill: a folder that cannot be made fails the run before any work or output
        std::fs::create_dir_all(dir).map_err(|e| format!("--intermediates {}: {e}", dir.display()))?;
    }
    let format = match params.output.format {
        Some(f) => f,
        None => io::Format::from_path(output)
            .ok_or_else(|| format!("{}: unknown output extension (use .ply, .obj, .stl or .off)", output.display()))?,
    };
    // checked before the fill, which can take long on a large mesh
    if let Some(folder) = output.parent().filter(|p| !p.as_os_str().is_empty() && !p.is_dir()) {
        return Err(format!("{}: the folder {} does not exist", output.display(), folder.display()));
    }
    let t_read = std::time::Instant::now();
    let mesh = io::read_path(input, &ReadLimits::default()).map_err(|e| format!("{}: {e}", input.display()))?;
    let prepared = validate::prepare(mesh).map_err(|e| format!("{}: {e}", input.display()))?;
    let read_s = t_read.elapsed().as_secs_f64();
    let bar = if quiet {
        None
    } else {
        let b = indicatif::ProgressBar::new(1000);
        b.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {msg:12} [{bar:40}] {percent:>3}% {elapsed}").expect("valid template"),
        );
        Some(b)
    };
    let ctl = BarControl { bar };
    let outcome = fill_holes_owned(prepared, &params, &ctl).map_err(|e| format!("{}: {e}", input.display()))?;
    if let Some(b) = &ctl.bar {
        b.finish_and_clear();
    }
    let t_write = std::time::Instant::now();
    io::write_path(
        &outcome.mesh,
        output,
        format,
        &WriteOptions {
            binary: params.output.binary,
        },
    )
    .map_err(|e| format!("{}: {e}", output.display()))?;
    let write_s = t_write.elapsed().as_secs_f64();
    if let Some(dir) = intermediates {
        write_intermediates(dir, &outcome.intermediates)?;
    }
    let r = &outcome.report;
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    for n in &r.notes {
        eprintln!("note: {n}");
    }
    for f in &r.failed {
        eprintln!("warning: hole (loop {}) NOT filled, left open: {}", f.loop_index, f.reason);
    }
    for h in &r.holes {
        let stages: Vec<String> = h.stage_times.iter().map(|s| format!("{} {:.3}s", s.stage, s.seconds)).collect();
        let rim = h.rim.as_ref().map_or(String::new(), |r| {
            format!("; rim {:.1}° (surroundings {:.1}°)", r.rim_deg, r.surroundings_deg)
        });
        // The window's scale, when it is not one mean edge per sample.
        let spacing = match h.sample_spacing {
            Some(sp) if sp != 1.0 => format!("; signature samples {sp:.2} mean edges apart"),
            _ => String::new(),
        };
        // The thesis' explicit flow, which `auto` picks for broadband (scan) relief.
        let smoothing = match h.coarse_smoothing {
            Some(meshmend::fill::params::SmoothingMethod::Explicit) => "; coarse surface smoothed explicitly",
            _ => "",
        };
        eprintln!(
            "hole (loop {}): {} boundary edges, +{} vertices, +{} faces; {}{rim}{spacing}{smoothing}",
            h.loop_index,
            h.boundary_edges,
            h.vertices_added,
            h.faces_added,
            stages.join(", ")
        );
        for w in &h.warnings {
            eprintln!("  warning: {w}");
        }
        for n in &h.notes {
            eprintln!("  note: {n}");
        }
    }
    let stages: Vec<String> = r.stage_times.iter().map(|s| format!("{} {:.3}s", s.stage, s.seconds)).collect();
    eprintln!(
        "filled {} hole(s) in {:.3}s ({}; read {:.3}s, write {:.3}s)",
        r.holes.len(),
        r.seconds,
        stages.join(", "),
        read_s,
        write_s
    );
    if print_report {
        // stdout is the report alone, so that it pipes into a JSON reader; its `seconds` is
        // the fill time the PEER_INFO line would carry.
        println!("{}", serde_json::to_string_pretty(r).expect("serializable"));
    } else {
        // The shared benchmark harness (../shared/eval/bench.py) reads the in-library fill
        // time from this line.
        println!("PEER_INFO {}", serde_json::json!({ "fill_s": r.seconds }));
    }
    Ok(())
}

/// Writes `hole{i}-coarse.ply` (S with its fill) and `hole{i}-relief.ply` (the domain with the
/// relief's normal component as colour) for each hole.
fn write_intermediates(dir: &Path, items: &[(usize, meshmend::fill::relief_fill::ReliefDebug)]) -> Result<(), String> {
    use meshmend::mesh::{ScalarKind, VertexProperty};
    for (li, d) in items {
        let coarse = dir.join(format!("hole{li}-coarse.ply"));
        io::write_path(&d.coarse, &coarse, io::Format::Ply, &WriteOptions { binary: true })
            .map_err(|e| format!("{}: {e}", coarse.display()))?;
        let mut colored = d.coarse.clone();
        let scale = d.relief.iter().map(|r| r.y.abs()).fold(0.0, f64::max).max(f64::MIN_POSITIVE);
        let channel = |name: &str, f: &dyn Fn(f64) -> f64| VertexProperty {
            name: name.into(),
            kind: ScalarKind::U8,
            values: d
                .relief
                .iter()
                .map(|r| (f(r.y / scale) * 255.0).round().clamp(0.0, 255.0))
                .collect(),
        };
        colored.vertex_props = vec![
            channel("red", &|t| 0.5 + 0.5 * t.max(0.0)),
            channel("green", &|t| 0.5 - 0.5 * t.abs()),
            channel("blue", &|t| 0.5 + 0.5 * (-t).max(0.0)),
        ];
        let relief = dir.join(format!("hole{li}-relief.ply"));
        io::write_path(&colored, &relief, io::Format::Ply, &WriteOptions { binary: true })
            .map_err(|e| format!("{}: {e}", relief.display()))?;
    }
    Ok(())
}
