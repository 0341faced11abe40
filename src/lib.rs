//! meshmend: fills holes in triangle meshes with patches that follow the surrounding shape
//! and continue its relief (see DESIGN.md). Layers, each depending only on those below it:
//!
//! - [`service`]: HTTP API, job store, workers, configuration;
//! - [`fill`]: the hole-filling pipeline, one step per file;
//! - [`geometry`]: operators, solvers, parameterization;
//! - [`mesh`]: data, I/O, topology, boundary loops.

pub mod fill;
pub mod geometry;
pub mod mesh;
pub mod service;
