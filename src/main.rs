//! The `meshmend` command line: inspect holes, convert formats, fill, serve.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use meshmend::mesh::holes::{DEFAULT_OUTER_AREA_FRACTION, boundary_loops, classify_outer};
use meshmend::mesh::io::{self, ReadLimits, WriteOptions};
use meshmend::mesh::validate;

#[derive(Parser)]
#[command(name = "meshmend", version, about = "Fill holes in 3D scans, continuing the surrounding relief")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// List the boundary loops of a mesh and which are holes.
    Holes {
        file: PathBuf,
        /// Print JSON instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Convert between formats (by the output's extension).
    Convert {
        input: PathBuf,
        output: PathBuf,
        /// Write text instead of binary where the format has both.
        #[arg(long)]
        ascii: bool,
    },
    /// Run the HTTP service.
    Serve(meshmend::service::ServeArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Holes { file, json } => cmd_holes(&file, json),
        Command::Convert { input, output, ascii } => cmd_convert(&input, &output, ascii),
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

fn cmd_holes(file: &PathBuf, json: bool) -> Result<(), String> {
    let mesh = io::read_path(file, &ReadLimits::default()).map_err(|e| format!("{}: {e}", file.display()))?;
    let prepared = validate::prepare(mesh).map_err(|e| format!("{}: {e}", file.display()))?;
    let mut loops = boundary_loops(&prepared.mesh, &prepared.topology);
    let area = prepared.mesh.area();
    classify_outer(&mut loops, area, DEFAULT_OUTER_AREA_FRACTION);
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
        println!("{} vertices, {} faces, {} boundary loop(s)", prepared.mesh.vertex_count(), prepared.mesh.face_count(), loops.len());
        println!("{:>5} {:>8} {:>12} {:>12}  kind", "loop", "edges", "perimeter", "area");
        for (i, l) in loops.iter().enumerate() {
            let kind = if l.outer { "outer" } else { "hole" };
            println!("{i:>5} {:>8} {:>12.4} {:>12.4}  {kind}", l.boundary_edges, l.perimeter, l.area);
        }
    }
    Ok(())
}

fn cmd_convert(input: &PathBuf, output: &PathBuf, ascii: bool) -> Result<(), String> {
    let mesh = io::read_path(input, &ReadLimits::default()).map_err(|e| format!("{}: {e}", input.display()))?;
    let format = io::Format::from_path(output).ok_or_else(|| format!("{}: unknown output extension (use .ply, .obj, .stl or .off)", output.display()))?;
    io::write_path(&mesh, output, format, &WriteOptions { binary: !ascii }).map_err(|e| format!("{}: {e}", output.display()))
}
