//! Validation and documented repairs between reading a file and filling it.
//!
//! Decisions (README "Input rules"): coordinates must be finite (error naming the vertex);
//! indices must be in range (error); faces that repeat a vertex are *dropped* with a warning
//! (they carry no area and no connectivity a fill needs); zero-area faces with three distinct
//! vertices are kept and counted (the geometry guards against them); inconsistent orientation
//! is repaired by flipping faces, with a warning; non-manifold edges, bow-tie vertices and
//! non-orientable surfaces are errors; an empty mesh is an error.

use super::topology::{Topology, TopologyError, orient_faces};
use super::Mesh;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("the mesh has no faces")]
    Empty,
    #[error("vertex {vertex} has a non-finite coordinate ({value})")]
    NonFinite { vertex: usize, value: f64 },
    #[error("vertex {vertex} has a coordinate of magnitude {value:e}, beyond {MAX_COORDINATE:e}: squared lengths and areas would overflow; rescale the mesh")]
    CoordinateTooLarge { vertex: usize, value: f64 },
    #[error(transparent)]
    Topology(#[from] TopologyError),
}

/// A mesh ready for the pipeline, with its topology and what was repaired.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub mesh: Mesh,
    pub topology: Topology,
    pub warnings: Vec<String>,
}

/// Largest coordinate magnitude accepted: squared lengths and products of areas must stay
/// finite in f64 (≈1.8e308).
pub const MAX_COORDINATE: f64 = 1e75;

/// Checks finiteness, magnitude and index range; cheap, no allocation.
pub fn check_values(mesh: &Mesh) -> Result<(), MeshError> {
    for (i, p) in mesh.positions.iter().enumerate() {
        for &c in p.iter() {
            if !c.is_finite() {
                return Err(MeshError::NonFinite { vertex: i, value: c });
            }
            if c.abs() > MAX_COORDINATE {
                return Err(MeshError::CoordinateTooLarge { vertex: i, value: c });
            }
        }
    }
    let n = mesh.positions.len();
    for (fi, f) in mesh.faces.iter().enumerate() {
        for &v in f {
            if v as usize >= n {
                return Err(TopologyError::IndexOutOfRange { face: fi, index: v, vertex_count: n }.into());
            }
        }
    }
    Ok(())
}

/// Validates `mesh`, applies the documented repairs and builds its topology.
///
/// Dropping degenerate faces changes face order only by removal, so original faces keep
/// their relative order; vertex positions are never touched.
pub fn prepare(mut mesh: Mesh) -> Result<Prepared, MeshError> {
    check_values(&mesh)?;
    let mut warnings = Vec::new();
    let before = mesh.faces.len();
    mesh.faces.retain(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2]);
    let dropped = before - mesh.faces.len();
    if dropped > 0 {
        warnings.push(format!("dropped {dropped} degenerate face(s) that repeat a vertex"));
    }
    if mesh.faces.is_empty() {
        return Err(MeshError::Empty);
    }
    let zero_area = (0..mesh.faces.len()).filter(|&f| mesh.face_normal_scaled(f).norm_squared() == 0.0).count();
    if zero_area > 0 {
        warnings.push(format!("{zero_area} face(s) have zero area (kept)"));
    }
    let topology = match Topology::build(mesh.positions.len(), &mesh.faces) {
        Ok(t) => t,
        Err(TopologyError::InconsistentOrientation { .. }) => {
            let flipped = orient_faces(mesh.positions.len(), &mut mesh.faces)?;
            warnings.push(format!("flipped {flipped} face(s) to make the orientation consistent"));
            Topology::build(mesh.positions.len(), &mesh.faces)?
        }
        Err(e) => return Err(e.into()),
    };
    Ok(Prepared { mesh, topology, warnings })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Vec3;

    #[test]
    fn huge_and_non_finite_coordinates_are_named() {
        let tri = |z: f64| Mesh::new(vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 1.0, z)], vec![[0, 1, 2]]);
        assert!(matches!(prepare(tri(1e200)), Err(MeshError::CoordinateTooLarge { vertex: 2, .. })));
        assert!(matches!(prepare(tri(f64::NAN)), Err(MeshError::NonFinite { vertex: 2, .. })));
        assert!(prepare(tri(1e70)).is_ok());
    }
}
