//! Mesh readers and writers: PLY (ascii, binary little/big endian), OBJ, STL (ascii, binary)
//! and OFF.
//!
//! # Reading
//! [`read_path`], [`read_from`] and [`read_bytes`] pick the format from the path's extension
//! or, when there is none, from the first bytes ([`detect_format`]). Every reader:
//! - checks declared counts against [`ReadLimits`] *before* allocating, and pre-allocates at
//!   most what the rest of the input could hold (a header declaring 4 billion vertices in a
//!   1 KiB file allocates nothing of that size);
//! - rejects non-finite coordinates, indices out of range, faces with fewer than 3 corners,
//!   truncated input, trailing data after the declared elements (a header count that lies)
//!   and garbage, with a typed [`MeshIoError`] naming the element and the line or byte offset;
//! - fan-triangulates polygons (`[p0, pi, pi+1]`), keeping the polygon's winding;
//! - never panics on any input (fuzzed, see `fuzz/`).
//!
//! Faces that repeat a vertex are *kept* here; [`crate::mesh::validate`] drops them with a
//! warning. What each format keeps of the extra data is documented in its module:
//! [`ply`], [`obj`], [`stl`], [`off`].
//!
//! # Writing
//! [`write_path`] / [`write_to`] are deterministic (same mesh → same bytes) and text formats
//! print floats with Rust's shortest round-trip formatting, so write → read → write is
//! byte-identical for every format.

use std::fmt;
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::Path;

use super::Mesh;

mod input;
pub mod obj;
pub mod off;
pub mod ply;
pub mod stl;

use input::Input;

pub use ply::PlyEncoding;

/// File formats meshmend reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Ply,
    Obj,
    Stl,
    Off,
}

impl fmt::Display for Format {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Format::Ply => "PLY",
            Format::Obj => "OBJ",
            Format::Stl => "STL",
            Format::Off => "OFF",
        })
    }
}

/// Limits checked while reading, before allocating for declared counts.
#[derive(Clone, Copy, Debug)]
pub struct ReadLimits {
    pub max_vertices: usize,
    /// Maximum number of triangles (after fan triangulation).
    pub max_faces: usize,
}

impl Default for ReadLimits {
    fn default() -> Self {
        ReadLimits {
            max_vertices: 50_000_000,
            max_faces: 100_000_000,
        }
    }
}

/// Where in the input an error was found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Location {
    /// 1-based line number (text formats and headers).
    Line(usize),
    /// Byte offset from the start of the input (binary formats).
    Byte(u64),
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Location::Line(l) => write!(f, "line {l}"),
            Location::Byte(b) => write!(f, "byte offset {b}"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum MeshIoError {
    #[error("I/O error: {0}")]
    Io(#[from] std::io::Error),
    #[error("unrecognized mesh format")]
    UnknownFormat,
    /// Kept for callers of the first API; the readers use the typed variants below.
    #[error("{0}")]
    Parse(String),
    #[error("the input is empty")]
    Empty,
    #[error("{format}: invalid header{}: {message}", line.map(|l| format!(" (line {l})")).unwrap_or_default())]
    Header {
        format: Format,
        line: Option<usize>,
        message: String,
    },
    #[error("{format}: unsupported: {message}")]
    Unsupported { format: Format, message: String },
    #[error("{format}: the input ends at {location} while reading {element} {index} of {declared} declared")]
    Truncated {
        format: Format,
        element: &'static str,
        index: u64,
        declared: u64,
        location: Location,
    },
    #[error("{format}: {location}: {message}")]
    Syntax {
        format: Format,
        location: Location,
        message: String,
    },
    #[error("{format}: {element} has a non-finite coordinate ({value}) at {location}")]
    NonFiniteCoordinate {
        format: Format,
        element: String,
        value: f64,
        location: Location,
    },
    #[error("{format}: face {face} refers to vertex {index}, but there are {vertex_count} vertices ({location})")]
    IndexOutOfRange {
        format: Format,
        face: u64,
        index: i64,
        vertex_count: u64,
        location: Location,
    },
    #[error("{format}: face {face} has {count} corner(s); a face needs at least 3 ({location})")]
    FaceTooSmall {
        format: Format,
        face: u64,
        count: i64,
        location: Location,
    },
    #[error("{element} count {declared} exceeds the limit of {limit}")]
    LimitExceeded {
        element: &'static str,
        declared: u64,
        limit: usize,
    },
    #[error("{format}: the header count does not match the data: {message} ({location})")]
    CountMismatch {
        format: Format,
        location: Location,
        message: String,
    },
    #[error("line {line} is longer than {limit} bytes")]
    LineTooLong { line: usize, limit: usize },
    #[error("cannot write {format}: {message}")]
    Unwritable { format: Format, message: String },
}

/// Options for writing.
#[derive(Clone, Copy, Debug)]
pub struct WriteOptions {
    /// Binary where the format has both (PLY: little endian; use [`ply::write`] for big
    /// endian). OBJ and OFF are always text.
    pub binary: bool,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions { binary: true }
    }
}

const UTF8_BOM: &[u8] = b"\xef\xbb\xbf";

/// How many bytes [`detect_format`] looks at.
pub const DETECT_BYTES: usize = 512;

/// How far a reader looks when the first [`DETECT_BYTES`] are all comments or blank lines (an
/// OBJ or OFF that opens with a long comment block, as exporters write): the first keyword
/// is then looked for this far.
pub const DETECT_COMMENT_BYTES: usize = 64 * 1024;

/// Guesses the format from the first bytes of a file ([`DETECT_BYTES`] suffice unless they are
/// all comments; a longer start gives the same answer where those do, and finds the keyword
/// after a long comment block) and, when known, the total size (which tells a binary STL whose
/// header starts with `solid` apart).
pub fn detect_format(first: &[u8], total_len: Option<u64>) -> Option<Format> {
    if first.starts_with(b"ply\n") || first.starts_with(b"ply\r\n") {
        return Some(Format::Ply);
    }
    if stl::looks_binary(first, total_len) {
        return Some(Format::Stl);
    }
    // Text: skip blank lines and '#' comments (OBJ and OFF both allow them), then look at
    // the first keyword.
    let text_end = first.iter().position(|&b| b == 0).unwrap_or(first.len());
    let text = &first[..text_end];
    let text = text.strip_prefix(UTF8_BOM).unwrap_or(text);
    let mut keyword: Option<&[u8]> = None;
    for line in text.split(|&b| b == b'\n') {
        let line = line.trim_ascii();
        if line.is_empty() || line.starts_with(b"#") {
            continue;
        }
        keyword = line.split(|b| b.is_ascii_whitespace()).next();
        break;
    }
    match keyword? {
        b"solid" => Some(Format::Stl),
        b"OFF" => Some(Format::Off),
        k if k.ends_with(b"OFF") && k.len() <= 6 => Some(Format::Off),
        b"v" | b"vn" | b"vt" | b"vp" | b"f" | b"o" | b"g" | b"s" | b"mtllib" | b"usemtl" => Some(Format::Obj),
        _ => None,
    }
}

/// Reads a mesh from a file, by its extension or else by its content.
pub fn read_path(path: &Path, limits: &ReadLimits) -> Result<Mesh, MeshIoError> {
    let file = File::open(path)?;
    let len = file.metadata().ok().filter(|m| m.is_file()).map(|m| m.len());
    read_with_size(file, Format::from_path(path), limits, len)
}

/// Reads a mesh from any reader. Without a size, pre-allocation is capped at a fixed amount
/// (and grows as data actually arrives), so a lying header still cannot allocate much.
pub fn read_from<R: Read>(reader: R, format: Option<Format>, limits: &ReadLimits) -> Result<Mesh, MeshIoError> {
    read_with_size(reader, format, limits, None)
}

/// Reads a mesh from bytes in memory.
pub fn read_bytes(bytes: &[u8], format: Option<Format>, limits: &ReadLimits) -> Result<Mesh, MeshIoError> {
    read_with_size(bytes, format, limits, Some(bytes.len() as u64))
}

/// Reads with an optional known total size (used to bound pre-allocation and to tell binary
/// STL from ascii).
pub fn read_with_size<R: Read>(
    reader: R,
    format: Option<Format>,
    limits: &ReadLimits,
    total_len: Option<u64>,
) -> Result<Mesh, MeshIoError> {
    let mut input = Input::new(reader, total_len);
    let first = input.peek(DETECT_BYTES)?;
    if first.is_empty() {
        return Err(MeshIoError::Empty);
    }
    let format = match format {
        Some(f) => f,
        None => match detect_format(first, total_len) {
            Some(f) => f,
            None if first.len() == DETECT_BYTES => {
                let more = input.peek(DETECT_COMMENT_BYTES)?;
                detect_format(more, total_len).ok_or(MeshIoError::UnknownFormat)?
            }
            None => return Err(MeshIoError::UnknownFormat),
        },
    };
    let first = input.peek(DETECT_BYTES)?;
    // Editors on Windows prefix text files with a byte-order mark; it is not a statement.
    if matches!(format, Format::Obj | Format::Off) && first.starts_with(UTF8_BOM) {
        input.skip(UTF8_BOM.len() as u64)?;
    }
    match format {
        Format::Ply => ply::read(&mut input, limits),
        Format::Obj => obj::read(&mut input, limits),
        Format::Stl => stl::read(&mut input, limits),
        Format::Off => off::read(&mut input, limits),
    }
}

/// Writes `mesh` to `path`. On error the partial file is removed.
pub fn write_path(mesh: &Mesh, path: &Path, format: Format, opts: &WriteOptions) -> Result<(), MeshIoError> {
    check_writable(mesh, format)?;
    let file = File::create(path)?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    let result = write_to(mesh, &mut out, format, opts).and_then(|()| out.flush().map_err(MeshIoError::from));
    if result.is_err() {
        drop(out);
        let _ = std::fs::remove_file(path);
    }
    result
}

/// Writes `mesh` in `format` to any writer (buffer it: writers issue many small writes).
pub fn write_to<W: Write>(mesh: &Mesh, out: &mut W, format: Format, opts: &WriteOptions) -> Result<(), MeshIoError> {
    match format {
        Format::Ply => {
            let enc = if opts.binary {
                PlyEncoding::BinaryLittleEndian
            } else {
                PlyEncoding::Ascii
            };
            ply::write(mesh, out, enc)
        }
        Format::Obj => obj::write(mesh, out),
        Format::Stl => stl::write(mesh, out, opts.binary),
        Format::Off => off::write(mesh, out),
    }
}

/// Writes into a fresh `Vec<u8>`.
pub fn write_bytes(mesh: &Mesh, format: Format, opts: &WriteOptions) -> Result<Vec<u8>, MeshIoError> {
    let mut out = Vec::new();
    write_to(mesh, &mut out, format, opts)?;
    Ok(out)
}

/// What every writer refuses: a file our own readers would reject.
fn check_writable(mesh: &Mesh, format: Format) -> Result<(), MeshIoError> {
    let bad = |message: String| MeshIoError::Unwritable { format, message };
    for (i, p) in mesh.positions.iter().enumerate() {
        if let Some(c) = p.iter().find(|c| !c.is_finite()) {
            return Err(bad(format!("vertex {i} has a non-finite coordinate ({c})")));
        }
    }
    let n = mesh.positions.len();
    for (fi, f) in mesh.faces.iter().enumerate() {
        if let Some(&v) = f.iter().find(|&&v| v as usize >= n) {
            return Err(bad(format!("face {fi} refers to vertex {v}, but there are {n} vertices")));
        }
    }
    for p in &mesh.vertex_props {
        if p.values.len() != n {
            return Err(bad(format!("property '{}' has {} values for {n} vertices", p.name, p.values.len())));
        }
    }
    Ok(())
}

/// Pre-allocation for `declared` elements of at least `min_bytes` each: never more than the
/// rest of the input could hold, and with an unknown size never more than a fixed cap.
pub(crate) fn prealloc<R: Read>(input: &Input<R>, declared: u64, min_bytes: u64) -> usize {
    const UNKNOWN_SIZE_CAP: u64 = 1 << 16;
    let fit = match input.remaining_hint() {
        Some(rem) => rem / min_bytes.max(1),
        None => UNKNOWN_SIZE_CAP,
    };
    usize::try_from(declared.min(fit)).unwrap_or(0)
}

/// Writes an f64 with Rust's shortest representation that parses back to the same bits.
#[inline]
pub(crate) fn push_f64(out: &mut Vec<u8>, v: f64) {
    use std::io::Write as _;
    // Writing to a Vec cannot fail.
    let _ = write!(out, "{v}");
}

impl Format {
    /// The format named by a path's extension (case-insensitive).
    pub fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        match ext.as_str() {
            "ply" => Some(Format::Ply),
            "obj" => Some(Format::Obj),
            "stl" => Some(Format::Stl),
            "off" => Some(Format::Off),
            _ => None,
        }
    }
}
