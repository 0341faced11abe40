//! The coarse surface S on the working domain (DESIGN §2.3, §2.4 on S): the offset region is
//! smoothed so that only the low frequencies remain, then the fill is faired against the
//! smoothed surroundings (not the bumpy ones).
//!
//! Two smoothers. `Implicit` (default): one step `(A + t·Lc)·P' = A·P` (cotangent stiffness,
//! barycentric areas) which damps a wave of wavelength λ by `1/(1 + t·(2π/λ)²)`; `t` is tied
//! to the signature window so that relief at the window's scale is damped to ≈5%, i.e. fully
//! separated. `Explicit`: the thesis' curvature flow `P ← P + λ·L̂(P)` with normalized cotangent
//! weights. In both, the rim of the region stays fixed, and the hole loop is smoothed as a
//! curve over its two boundary neighbours with `1/|e|` weights; its motion is kept along the
//! surface normal only, so the loop loses its relief without shrinking (curve-shortening would
//! pull the loop inward and stretch the region's faces next to it).

use super::fair::{FairError, fair_patch, fair_with_data};
use super::offset::Domain;
use super::params::{Smoothing, SmoothingMethod};
use crate::geometry::laplacian::cotan_weights;
use crate::geometry::sparse::SpdSolver;
use crate::geometry::vertex_normals;
use crate::mesh::topology::{NONE, Topology};
use crate::mesh::Vec3;

/// `t` of the implicit bi-Laplacian step for a window `window_length` wide: damps that
/// wavelength to 5 %: `1/(1 + t κ⁴) = 0.05 ⇔ t = 19/κ⁴`, κ = 2π/λ.
pub fn implicit_strength(window_length: f64) -> f64 {
    let k = 2.0 * std::f64::consts::PI / window_length.max(f64::MIN_POSITIVE);
    19.0 / k.powi(4)
}

/// S positions for every vertex of the domain.
pub fn coarse_surface(dom: &Domain, smoothing: &Smoothing, window_length: f64) -> Result<Vec<Vec3>, FairError> {
    let nr = dom.n_region;
    let region_faces = &dom.faces[..dom.n_region_faces];
    let region_pos = &dom.positions[..nr];
    let region_topo = Topology::build(nr, region_faces)?;
    let mut on_rim = vec![false; nr];
    for &v in &dom.rim {
        on_rim[v as usize] = true;
    }
    let mut on_loop = vec![false; nr];
    for &v in &dom.hole_loop {
        on_loop[v as usize] = true;
    }
    let normals = vertex_normals(region_pos, &region_topo);
    let mut s: Vec<Vec3> = region_pos.to_vec();
    match smoothing.method {
        SmoothingMethod::Implicit => {
            let t = implicit_strength(window_length);
            smooth_loop_implicit(&mut s, &dom.hole_loop, &normals, t)?;
            // interior of the region, loop and rim fixed
            let free: Vec<bool> = (0..nr).map(|v| !on_rim[v] && !on_loop[v]).collect();
            fair_with_data(&mut s, region_faces, &free, 1.0 / t)?;
        }
        SmoothingMethod::Explicit => {
            let (hw, _) = cotan_weights(region_pos, &region_topo);
            let lambda = smoothing.lambda;
            let m = dom.hole_loop.len();
            for _ in 0..smoothing.iterations {
                let prev = s.clone();
                for v in 0..nr as u32 {
                    if on_rim[v as usize] || on_loop[v as usize] {
                        continue;
                    }
                    let mut acc = Vec3::zeros();
                    let mut wsum = 0.0;
                    for h in region_topo.outgoing(v) {
                        let o = region_topo.opposite(h);
                        let w = (hw[h as usize] + if o == NONE { 0.0 } else { hw[o as usize] }).max(0.0);
                        acc += (prev[region_topo.to(h) as usize] - prev[v as usize]) * w;
                        wsum += w;
                    }
                    if wsum > 0.0 {
                        s[v as usize] = prev[v as usize] + acc * (lambda / wsum);
                    }
                }
                for i in 0..m {
                    let v = dom.hole_loop[i] as usize;
                    let a = prev[dom.hole_loop[(i + m - 1) % m] as usize];
                    let b = prev[dom.hole_loop[(i + 1) % m] as usize];
                    let (wa, wb) = (1.0 / (a - prev[v]).norm().max(1e-300), 1.0 / (b - prev[v]).norm().max(1e-300));
                    let d = ((a - prev[v]) * wa + (b - prev[v]) * wb) * (lambda / (wa + wb));
                    s[v] = prev[v] + normals[v] * normals[v].dot(&d);
                }
            }
        }
    }
    // Coarse fill: fair the fill against the smoothed surroundings.
    let mut all = s;
    all.extend_from_slice(&dom.positions[nr..]);
    let free: Vec<bool> = (0..all.len()).map(|v| v >= nr).collect();
    fair_patch(&mut all, &dom.faces, &free)?;
    Ok(all)
}

/// Implicit curve smoothing of the hole loop, `(M + t·K·M⁻¹·K)x = M·x0` with `1/|e|` stiffness
/// K and half-edge-length masses M (the 4th-order filter of the region, along the curve),
/// displacement kept along the surface normal.
fn smooth_loop_implicit(s: &mut [Vec3], hole_loop: &[u32], normals: &[Vec3], t: f64) -> Result<(), FairError> {
    let m = hole_loop.len();
    let p = |i: usize| s[hole_loop[i % m] as usize];
    let len: Vec<f64> = (0..m).map(|i| (p(i + 1) - p(i)).norm().max(1e-300)).collect();
    let mass: Vec<f64> = (0..m).map(|i| 0.5 * (len[(i + m - 1) % m] + len[i])).collect();
    // K row i: (i-1: -1/l_{i-1}), (i: 1/l_{i-1} + 1/l_i), (i+1: -1/l_i)
    let krow = |i: usize| -> [(usize, f64); 3] {
        let (lp, ln) = (len[(i + m - 1) % m], len[i]);
        [((i + m - 1) % m, -1.0 / lp), (i, 1.0 / lp + 1.0 / ln), ((i + 1) % m, -1.0 / ln)]
    };
    let mut trip = Vec::with_capacity(10 * m);
    let mut rhs = Vec::with_capacity(m);
    for i in 0..m {
        trip.push((i, i, mass[i]));
        rhs.push(p(i) * mass[i]);
    }
    for kk in 0..m {
        let row = krow(kk);
        for &(a, va) in &row {
            for &(b, vb) in &row {
                if b <= a {
                    trip.push((a, b, t * va * vb / mass[kk]));
                }
            }
        }
    }
    let solver = SpdSolver::new(m, &trip).map_err(|e| FairError::Solve(e.to_string()))?;
    let x = solver.solve(&rhs).map_err(|e| FairError::Solve(e.to_string()))?;
    for i in 0..m {
        let v = hole_loop[i] as usize;
        let n = normals[v];
        s[v] += n * n.dot(&(x[i] - s[v]));
    }
    Ok(())
}
