//! Mesh readers and writers (PLY, OBJ, STL, OFF). PLACEHOLDER API: implemented by the I/O work.

use std::path::Path;

use super::Mesh;

/// File formats meshmend reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    Ply,
    Obj,
    Stl,
    Off,
}

/// Limits checked while reading, before allocating for declared counts.
#[derive(Clone, Copy, Debug)]
pub struct ReadLimits {
    pub max_vertices: usize,
    pub max_faces: usize,
}

impl Default for ReadLimits {
    fn default() -> Self {
        ReadLimits { max_vertices: 50_000_000, max_faces: 100_000_000 }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum MeshIoError {
    #[error("I/O error: {0}")]
    Io(#[from] std::io::Error),
    #[error("unrecognized mesh format")]
    UnknownFormat,
    #[error("{0}")]
    Parse(String),
}

/// Options for writing.
#[derive(Clone, Copy, Debug)]
pub struct WriteOptions {
    pub binary: bool,
}

impl Default for WriteOptions {
    fn default() -> Self {
        WriteOptions { binary: true }
    }
}

pub fn read_path(_path: &Path, _limits: &ReadLimits) -> Result<Mesh, MeshIoError> {
    Err(MeshIoError::UnknownFormat)
}

pub fn write_path(_mesh: &Mesh, _path: &Path, _format: Format, _opts: &WriteOptions) -> Result<(), MeshIoError> {
    Err(MeshIoError::UnknownFormat)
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
