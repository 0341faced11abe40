//! Vertex normals and tangent frames on the coarse surface S (DESIGN §2.6), and the local
//! Jacobian of the (u, v) parameterization (DESIGN §2.7).

use nalgebra::{Matrix2, Matrix2x3, Matrix3};

use crate::mesh::Vec3;
use crate::mesh::topology::Topology;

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

/// Area-weighted per-vertex gradients `(∇u, ∇v)` of the piecewise-linear parameterization `uv`
/// (world-space 3-vectors): each face's constant gradient `∇f = 1/(2A) Σᵢ fᵢ (N_f × eᵢ)`
/// (`eᵢ` the edge opposite corner `i`, counter-clockwise), averaged over the faces around the
/// vertex with weights `A_f`. Zero-area faces are skipped; a vertex without any valid face
/// gets zero gradients. Not projected onto the vertex tangent plane. O(F).
pub fn vertex_uv_gradients(positions: &[Vec3], topo: &Topology, uv: &[[f64; 2]]) -> (Vec<Vec3>, Vec<Vec3>) {
    let n = topo.vertex_count();
    let mut gu = vec![Vec3::zeros(); n];
    let mut gv = vec![Vec3::zeros(); n];
    let mut wsum = vec![0.0; n];
    for tri in topo.faces() {
        let p = tri.map(|v| positions[v as usize]);
        let fnrm = (p[1] - p[0]).cross(&(p[2] - p[0]));
        let two_a = fnrm.norm();
        let l2: f64 = (0..3).map(|i| (p[(i + 1) % 3] - p[i]).norm_squared()).sum();
        if !(two_a.is_finite() && two_a > 1e-14 * l2) {
            continue;
        }
        let nf = fnrm / two_a;
        // A·∇f = ½ Σᵢ fᵢ (N × eᵢ)
        let mut agu = Vec3::zeros();
        let mut agv = Vec3::zeros();
        for i in 0..3 {
            let e = p[(i + 2) % 3] - p[(i + 1) % 3];
            let r = nf.cross(&e) * 0.5;
            let t = uv[tri[i] as usize];
            agu += r * t[0];
            agv += r * t[1];
        }
        let a = 0.5 * two_a;
        for &v in tri {
            gu[v as usize] += agu;
            gv[v as usize] += agv;
            wsum[v as usize] += a;
        }
    }
    for i in 0..n {
        if wsum[i] > 0.0 {
            gu[i] /= wsum[i];
            gv[i] /= wsum[i];
        }
    }
    (gu, gv)
}

/// A unit tangent perpendicular to the unit normal `n`, built from the coordinate axis least
/// aligned with `n` (deterministic fallback).
fn any_tangent(n: &Vec3) -> Vec3 {
    let a = n.map(f64::abs);
    let e = if a.x <= a.y && a.x <= a.z {
        Vec3::x()
    } else if a.y <= a.z {
        Vec3::y()
    } else {
        Vec3::z()
    };
    (e - n * n.dot(&e)).normalize()
}

/// The frame matrix with rows `(B, N, T)` from a unit normal and a (not necessarily tangent)
/// direction `g` for T.
fn frame_from(n: &Vec3, g: &Vec3) -> Matrix3<f64> {
    let gp = g - n * n.dot(g);
    let l = gp.norm();
    let t = if l.is_finite() && l > 1e-12 * g.norm() && l > 1e-300 {
        gp / l
    } else {
        any_tangent(n)
    };
    let b = n.cross(&t);
    Matrix3::from_rows(&[b.transpose(), n.transpose(), t.transpose()])
}

/// Tangent frames on S (DESIGN §2.6): per vertex the orthonormal matrix `M` with **rows**
/// `(B, N, T)`: `N` = [`vertex_normals`], `T` = area-averaged gradient of `u`
/// ([`vertex_uv_gradients`]) projected onto the tangent plane and normalized (any tangent,
/// deterministically chosen, if that vanishes), `B = N × T`. `det M = +1`.
///
/// World ↔ tangent: `δ_tan = M·δ_world`, `δ_world = Mᵀ·δ_tan`; `δ_tan.y` is the normal
/// component (positive = convex, with the outward δ of [`super::laplacian`]). O(F).
pub fn tangent_frames(positions: &[Vec3], topo: &Topology, uv: &[[f64; 2]]) -> Vec<Matrix3<f64>> {
    let normals = vertex_normals(positions, topo);
    tangent_frames_with_normals(&normals, positions, topo, uv)
}

/// [`tangent_frames`] with precomputed unit vertex normals.
pub fn tangent_frames_with_normals(normals: &[Vec3], positions: &[Vec3], topo: &Topology, uv: &[[f64; 2]]) -> Vec<Matrix3<f64>> {
    let (gu, _) = vertex_uv_gradients(positions, topo, uv);
    normals.iter().zip(&gu).map(|(n, g)| frame_from(n, g)).collect()
}

/// Per-vertex local Jacobian of the parameterization, world → (u, v) (DESIGN §2.7): the 2×3
/// matrix `J` with rows `∇u`, `∇v` (area-averaged, projected onto the vertex tangent plane of
/// `normals`), so that a small tangent step `Δx` maps to `Δ(u, v) ≈ J·Δx`. Combine with a frame
/// through [`jacobian_in_frame`] to step along T and B. O(F).
pub fn jacobian_world_to_uv(normals: &[Vec3], positions: &[Vec3], topo: &Topology, uv: &[[f64; 2]]) -> Vec<Matrix2x3<f64>> {
    let (gu, gv) = vertex_uv_gradients(positions, topo, uv);
    normals
        .iter()
        .zip(gu.iter().zip(&gv))
        .map(|(n, (a, b))| {
            let pa = a - n * n.dot(a);
            let pb = b - n * n.dot(b);
            Matrix2x3::from_rows(&[pa.transpose(), pb.transpose()])
        })
        .collect()
}

/// The Jacobian in the frame's (T, B) basis: the 2×2 matrix with columns `J·T` and `J·B`, so a
/// world step of `s_t` along T and `s_b` along B moves `(u, v)` by `J_tb·(s_t, s_b)`
/// (DESIGN §2.7: signature samples one world-space unit apart along T and B).
pub fn jacobian_in_frame(frame: &Matrix3<f64>, jac: &Matrix2x3<f64>) -> Matrix2<f64> {
    let b: Vec3 = frame.row(0).transpose();
    let t: Vec3 = frame.row(2).transpose();
    let jt = jac * t;
    let jb = jac * b;
    Matrix2::from_columns(&[jt, jb])
}
