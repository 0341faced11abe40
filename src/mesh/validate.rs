//! Validation and documented repairs between reading a file and filling it.
//!
//! Decisions (README "Input rules"): coordinates must be finite (error naming the vertex);
//! indices must be in range (error); faces that repeat a vertex are *dropped* with a warning
//! (they carry no area and no connectivity a fill needs), and so are exact repeats of an earlier
//! face (in either orientation); zero-area faces with three distinct
//! vertices are kept and counted (the geometry guards against them); inconsistent orientation
//! is repaired by flipping faces, with a warning; non-manifold edges, bow-tie vertices and
//! non-orientable surfaces are errors; an empty mesh, or one whose every face has zero area, is
//! an error.

use super::Mesh;
use super::topology::{Topology, TopologyError, orient_faces};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    #[error("the mesh has no faces")]
    Empty,
    #[error("vertex {vertex} has a non-finite coordinate ({value})")]
    NonFinite { vertex: usize, value: f64 },
    #[error(
        "vertex {vertex} has a coordinate of magnitude {value:e}, beyond {MAX_COORDINATE:e}: squared lengths and areas would overflow; rescale the mesh"
    )]
    CoordinateTooLarge { vertex: usize, value: f64 },
    #[error(
        "every face has zero area (the vertices coincide or lie on one line, or the mesh is too small to measure in double precision): there is no surface to fill"
    )]
    NoArea,
    #[error(transparent)]
    Topology(#[from] TopologyError),
}

/// A mesh ready for the pipeline, with its topology and what was repaired.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub mesh: Mesh,
    pub topology: Topology,
    pub warnings: Vec<String>,
    /// Total surface area of `mesh`.
    pub area: f64,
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
                return Err(TopologyError::IndexOutOfRange {
                    face: fi,
                    index: v,
                    vertex_count: n,
                }
                .into());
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
    // One pass for the zero-area count and the total area (the fill's outer-loop rule needs it).
    let mut zero_area = 0usize;
    let mut area = 0.0;
    for f in 0..mesh.faces.len() {
        let l2 = mesh.face_normal_scaled(f).norm_squared();
        zero_area += (l2 == 0.0) as usize;
        area += 0.5 * l2.sqrt();
    }
    if zero_area == mesh.faces.len() {
        // nothing to measure a hole against, nor to continue
        return Err(MeshError::NoArea);
    }
    if zero_area > 0 {
        warnings.push(format!("{zero_area} face(s) have zero area (kept)"));
    }
    let mut built = Topology::build(mesh.positions.len(), &mesh.faces);
    if matches!(
        built,
        Err(TopologyError::NonManifoldEdge { .. } | TopologyError::InconsistentOrientation { .. })
    ) {
        // Only on this error path (a clean mesh pays nothing): a face repeated with the same
        // three vertices, in either orientation, looks like a third face on its edges. It
        // carries nothing the first copy lacks, so the copy is dropped, as a repeated vertex is.
        let duplicates = drop_duplicate_faces(&mut mesh.faces);
        if duplicates > 0 {
            warnings.push(format!(
                "dropped {duplicates} duplicate face(s) (same three vertices as an earlier face)"
            ));
            built = Topology::build(mesh.positions.len(), &mesh.faces);
        }
    }
    let topology = match built {
        Ok(t) => t,
        Err(TopologyError::InconsistentOrientation { .. }) => {
            let flipped = orient_faces(mesh.positions.len(), &mut mesh.faces)?;
            warnings.push(format!("flipped {flipped} face(s) to make the orientation consistent"));
            Topology::build(mesh.positions.len(), &mesh.faces)?
        }
        Err(e) => return Err(e.into()),
    };
    Ok(Prepared {
        mesh,
        topology,
        warnings,
        area,
    })
}

/// Removes every face whose vertex set equals an earlier face's, keeping the first; the order
/// of the kept faces is unchanged. Returns how many were removed.
fn drop_duplicate_faces(faces: &mut Vec<[u32; 3]>) -> usize {
    let key = |f: &[u32; 3]| {
        let mut k = *f;
        k.sort_unstable();
        k
    };
    let mut order: Vec<u32> = (0..faces.len() as u32).collect();
    order.sort_unstable_by_key(|&i| (key(&faces[i as usize]), i));
    let mut keep = vec![true; faces.len()];
    for w in order.windows(2) {
        if key(&faces[w[0] as usize]) == key(&faces[w[1] as usize]) {
            keep[w[1] as usize] = false;
        }
    }
    let before = faces.len();
    let mut i = 0;
    faces.retain(|_| {
        i += 1;
        keep[i - 1]
    });
    before - faces.len()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Vec3;

    #[test]
    fn huge_and_non_finite_coordinates_are_named() {
        let tri = |z: f64| {
            Mesh::new(
                vec![Vec3::new(0.0, 0.0, 0.0), Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 1.0, z)],
                vec![[0, 1, 2]],
            )
        };
        assert!(matches!(prepare(tri(1e200)), Err(MeshError::CoordinateTooLarge { vertex: 2, .. })));
        assert!(matches!(prepare(tri(f64::NAN)), Err(MeshError::NonFinite { vertex: 2, .. })));
        assert!(prepare(tri(1e70)).is_ok());
    }

    /// A grid of `n × n` quads split into triangles, counter-clockwise seen from +z.
    fn grid(n: u32) -> Mesh {
        let mut positions = Vec::new();
        for j in 0..=n {
            for i in 0..=n {
                positions.push(Vec3::new(i as f64, j as f64, 0.0));
            }
        }
        let mut faces = Vec::new();
        for j in 0..n {
            for i in 0..n {
                let v = j * (n + 1) + i;
                faces.push([v, v + 1, v + n + 2]);
                faces.push([v, v + n + 2, v + n + 1]);
            }
        }
        Mesh::new(positions, faces)
    }

    #[test]
    fn a_mesh_without_area_is_an_error_and_a_few_flat_faces_are_kept() {
        let clean = grid(3);
        let mut collapsed = clean.clone();
        collapsed.positions.iter_mut().for_each(|p| *p = Vec3::new(1.0, 2.0, 3.0));
        assert_eq!(prepare(collapsed).unwrap_err(), MeshError::NoArea);
        let mut collinear = clean.clone();
        collinear
            .positions
            .iter_mut()
            .enumerate()
            .for_each(|(i, p)| *p = Vec3::new(i as f64, 2.0 * i as f64, 0.0));
        assert_eq!(prepare(collinear).unwrap_err(), MeshError::NoArea);
        // one zero-area face among others is kept, with a warning
        let mut one_flat = clean.clone();
        let [a, b, c] = one_flat.faces[0];
        one_flat.positions[c as usize] = 0.5 * (one_flat.positions[a as usize] + one_flat.positions[b as usize]);
        let p = prepare(one_flat).expect("valid");
        assert!(p.warnings.iter().any(|w| w.contains("zero area")), "{:?}", p.warnings);
        assert_eq!(p.mesh.faces.len(), clean.faces.len());
    }

    #[test]
    fn duplicate_faces_are_dropped_in_either_orientation() {
        let clean = grid(3);
        let mut mesh = clean.clone();
        mesh.faces.push(mesh.faces[4]); // same orientation
        let [a, b, c] = mesh.faces[7];
        mesh.faces.push([a, c, b]); // flipped copy
        let p = prepare(mesh).expect("duplicates are a repair, not an error");
        assert_eq!(p.mesh.faces, clean.faces);
        assert!(
            p.warnings.iter().any(|w| w.contains("dropped 2 duplicate face(s)")),
            "{:?}",
            p.warnings
        );
    }

    #[test]
    fn a_third_face_on_an_edge_is_still_an_error() {
        let mut mesh = grid(2);
        let n = mesh.positions.len() as u32;
        mesh.positions.push(Vec3::new(0.5, -0.5, 1.0));
        mesh.positions.push(Vec3::new(0.5, -0.5, -1.0));
        // two different fins on the boundary edge (0, 1): three faces share it
        mesh.faces.push([1, 0, n]);
        mesh.faces.push([1, 0, n + 1]);
        let r = prepare(mesh);
        assert!(
            matches!(r, Err(MeshError::Topology(TopologyError::NonManifoldEdge { .. }))),
            "{r:?}"
        );
    }
}
