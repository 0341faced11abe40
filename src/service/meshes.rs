//! Reading, validating and summarizing uploaded meshes for the service (blocking code: call
//! from `spawn_blocking`). Every failure is a 4xx [`Problem`] naming the reason.

use std::io::Read;
use std::path::Path;

use serde_json::json;

use super::problem::{Kind, Problem};
use crate::mesh::holes::{DEFAULT_OUTER_AREA_FRACTION, boundary_loops, classify_outer_by_component};
use crate::mesh::io::{self, Format, MeshIoError, ReadLimits};
use crate::mesh::validate::{self, Prepared};

pub fn format_name(f: Format) -> &'static str {
    match f {
        Format::Ply => "ply",
        Format::Obj => "obj",
        Format::Stl => "stl",
        Format::Off => "off",
    }
}

pub fn parse_format(s: &str) -> Option<Format> {
    match s.to_ascii_lowercase().as_str() {
        "ply" => Some(Format::Ply),
        "obj" => Some(Format::Obj),
        "stl" => Some(Format::Stl),
        "off" => Some(Format::Off),
        _ => None,
    }
}

/// Media type for downloads (IANA has `model/stl` and `model/obj`; none for PLY or OFF).
pub fn media_type(f: Format) -> &'static str {
    match f {
        Format::Stl => "model/stl",
        Format::Obj => "model/obj",
        Format::Ply | Format::Off => "application/octet-stream",
    }
}

pub fn limits(max_vertices: usize) -> ReadLimits {
    ReadLimits {
        max_vertices,
        max_faces: max_vertices.saturating_mul(4).max(1024),
    }
}

/// Tells the format of a stored upload from its first bytes (cheap; no parse).
pub fn sniff(path: &Path) -> Result<Format, Problem> {
    let mut f = std::fs::File::open(path).map_err(|e| Problem::internal(format!("reading the upload: {e}")))?;
    let len = f.metadata().map(|m| m.len()).ok();
    // Enough for a long opening comment block (see io::DETECT_COMMENT_BYTES).
    let mut first = vec![0u8; io::DETECT_COMMENT_BYTES];
    let mut n = 0;
    while n < first.len() {
        match f.read(&mut first[n..]) {
            Ok(0) => break,
            Ok(k) => n += k,
            Err(e) => return Err(Problem::internal(format!("reading the upload: {e}"))),
        }
    }
    if n == 0 {
        return Err(Problem::new(Kind::UnsupportedFormat, "the `mesh` part is empty"));
    }
    io::detect_format(&first[..n], len).ok_or_else(|| {
        Problem::new(
            Kind::UnsupportedFormat,
            "the `mesh` part is not a PLY, OBJ, STL or OFF file (its first bytes match none of them)",
        )
    })
}

/// Maps a reader error to its problem: too large → `mesh-too-large`, everything else about
/// the content → `invalid-mesh` (422).
pub fn io_problem(e: MeshIoError) -> Problem {
    match e {
        MeshIoError::LimitExceeded { .. } => Problem::new(Kind::MeshTooLarge, e.to_string()),
        MeshIoError::UnknownFormat | MeshIoError::Empty => Problem::new(Kind::UnsupportedFormat, e.to_string()),
        MeshIoError::Io(ref io) if !matches!(io.kind(), std::io::ErrorKind::UnexpectedEof | std::io::ErrorKind::InvalidData) => {
            Problem::internal(format!("reading the stored upload: {e}"))
        }
        other => Problem::new(Kind::InvalidMesh, other.to_string()),
    }
}

/// Reads and validates a stored mesh.
pub fn load(path: &Path, format: Format, max_vertices: usize) -> Result<Prepared, Problem> {
    let file = std::fs::File::open(path).map_err(|e| Problem::internal(format!("opening the upload: {e}")))?;
    let len = file.metadata().ok().map(|m| m.len());
    let reader = std::io::BufReader::with_capacity(1 << 16, file);
    let mesh = io::read_with_size(reader, Some(format), &limits(max_vertices), len).map_err(io_problem)?;
    if mesh.vertex_count() > max_vertices {
        return Err(Problem::new(
            Kind::MeshTooLarge,
            format!("the mesh has {} vertices; the limit is {max_vertices}", mesh.vertex_count()),
        ));
    }
    validate::prepare(mesh).map_err(|e| Problem::new(Kind::InvalidMesh, e.to_string()))
}

/// The input summary shown in a job: counts, repairs, and every boundary loop with whether
/// it is a hole (filled by `"holes": "auto"`) or the outer boundary of an open scan.
pub fn summarize(p: &Prepared, format: Format) -> serde_json::Value {
    let mut loops = boundary_loops(&p.mesh, &p.topology);
    let area = p.mesh.area();
    classify_outer_by_component(&p.mesh, &mut loops, DEFAULT_OUTER_AREA_FRACTION);
    let holes = loops.iter().filter(|l| !l.outer).count();
    json!({
        "format": format_name(format),
        "vertices": p.mesh.vertex_count(),
        "faces": p.mesh.face_count(),
        "area": area,
        "holes": holes,
        "loops": loops,
        "warnings": p.warnings,
    })
}
