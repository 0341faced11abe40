//! Vertex normals and tangent frames on the coarse surface S (DESIGN §2.6), and the local
//! Jacobian of the (u, v) parameterization (DESIGN §2.7).

use crate::mesh::topology::Topology;
use crate::mesh::Vec3;

/// Area-weighted vertex normals, normalized: `Nᵢ ∝ Σ_f (b − a) × (c − a)` over the faces around
/// `i` (each face's normal weighted by twice its area). Consistent with face orientation, so
/// outward on a closed surface whose faces are counter-clockwise seen from outside.
///
/// A vertex whose weighted sum vanishes (isolated, only degenerate faces, or cancelling faces)
/// falls back to the sum of its faces' *unit* normals, then to `+z`; the result is always a
/// finite unit vector. O(F).
pub fn vertex_normals(positions: &[Vec3], topo: &Topology) -> Vec<Vec3> {
    let n = topo.vertex_count();
    let mut acc = vec![Vec3::zeros(); n];
    let mut unit = vec![Vec3::zeros(); n];
    for tri in topo.faces() {
        let [a, b, c] = tri.map(|v| positions[v as usize]);
        let fnrm = (b - a).cross(&(c - a));
        let len = fnrm.norm();
        if !(len.is_finite() && len > 0.0) {
            continue;
        }
        let u = fnrm / len;
        for &v in tri {
            acc[v as usize] += fnrm;
            unit[v as usize] += u;
        }
    }
    acc.iter().zip(&unit).map(|(a, u)| normalize_or(a, u)).collect()
}

/// Normalizes `a`, else `b`, else returns `+z`.
fn normalize_or(a: &Vec3, b: &Vec3) -> Vec3 {
    for v in [a, b] {
        let l = v.norm();
        if l.is_finite() && l > 1e-300 {
            let r = v / l;
            if r.iter().all(|c| c.is_finite()) {
                return r;
            }
        }
    }
    Vec3::z()
}
