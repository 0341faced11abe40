//! The coarse surface S on the working domain (DESIGN §2.3, §2.4 on S): the offset region is
//! smoothed so that only the low frequencies remain, then the fill is faired against the
//! smoothed surroundings (not the bumpy ones).
//!
//! Two smoothers (`auto`, the default, picks one per hole in relief_fill.rs: explicit for
//! broadband relief, else implicit). `Implicit`: one bi-Laplacian solve over the whole domain D,
//! `min Σ|Lc·x|²/A + (1/t)·Σ_region A·|x − O|²`, rim fixed, the fill's vertices free and without
//! data: the region is low-passed with gain `1/(1 + t·κ⁴)` (a sphere's curvature is kept, relief
//! at the window scale is damped to ≈5 %, `t` tied to the window) and the fill is the smooth
//! continuation of the low-passed surroundings, loop included — no step between the two; the
//! fill is then faired again with the low-passed region fixed.
//! `Explicit`: the thesis' curvature flow `P ← P + λ·L̂(P)` with normalized cotangent weights,
//! the rim fixed and the hole loop smoothed as a curve over its two boundary neighbours with
//! `1/|e|` weights (motion along the surface normal, so the loop does not shrink); then the fill
//! is faired against the smoothed surroundings.

use super::fair::{FairError, fair_patch, fair_with_data_weights};
use super::offset::Domain;
use super::params::{Smoothing, SmoothingMethod};
use crate::geometry::laplacian::cotan_weights;
use crate::geometry::vertex_normals;
use crate::mesh::Vec3;
use crate::mesh::topology::{NONE, Topology};

/// `t` of the implicit bi-Laplacian step for a window `window_length` wide: damps that
/// wavelength to 5 %: `1/(1 + t κ⁴) = 0.05 ⇔ t = 19/κ⁴`, κ = 2π/λ.
pub fn implicit_strength(window_length: f64) -> f64 {
    let k = 2.0 * std::f64::consts::PI / window_length.max(f64::MIN_POSITIVE);
    19.0 / k.powi(4)
}

/// S positions for every vertex of the domain. `region_topo`: the topology of the region's
/// faces alone (`dom.faces[..dom.n_region_faces]`), which the caller also needs.
pub fn coarse_surface(dom: &Domain, region_topo: &Topology, smoothing: &Smoothing, window_length: f64) -> Result<Vec<Vec3>, FairError> {
    let nr = dom.n_region;
    let region_pos = &dom.positions[..nr];
    let mut on_rim = vec![false; nr];
    for &v in &dom.rim {
        on_rim[v as usize] = true;
    }
    let mut on_loop = vec![false; nr];
    for &v in &dom.hole_loop {
        on_loop[v as usize] = true;
    }
    let normals = vertex_normals(region_pos, region_topo);
    let mut s: Vec<Vec3> = region_pos.to_vec();
    match smoothing.method {
        // `auto` is resolved by the caller (relief_fill.rs); unresolved, it is the implicit step.
        SmoothingMethod::Implicit | SmoothingMethod::Auto => {
            // One solve over the whole domain, region and fill together, only the rim fixed:
            // region vertices (the loop included) are low-passed, fill vertices carry no data
            // and follow the smooth continuation of the low-passed surroundings. Smoothing the
            // loop apart from the region (as a curve) left a step between the two that the
            // fill carried inward as a bulge or a tilt of half the relief amplitude.
            let t = implicit_strength(window_length);
            let mut all = dom.positions.clone();
            let free: Vec<bool> = (0..all.len()).map(|v| v >= nr || !on_rim[v]).collect();
            let weights: Vec<f64> = (0..all.len()).map(|v| if v < nr { 1.0 / t } else { 0.0 }).collect();
            fair_with_data_weights(&mut all, &dom.faces, &free, &weights)?;
            // The joint solve's fill is a membrane that also pulls on the region around the
            // loop; re-fairing it from the smooth fill's positions with the whole low-passed
            // region fixed (loop and outer ring: tangent continuity with S) keeps more of a
            // curved surface's shape. With the synthesized relief zeroed (S alone), drift_rms
            // bunny 1.024 → 0.930, dragon 0.111 → 0.097, cylinder 0.334 → 0.299, igea
            // 0.375 → 0.399, sphere-hex 0.133 → 0.140.
            all[nr..].copy_from_slice(&dom.positions[nr..]);
            let fill_only: Vec<bool> = (0..all.len()).map(|v| v >= nr).collect();
            fair_patch(&mut all, &dom.faces, &fill_only)?;
            return Ok(all);
        }
        SmoothingMethod::Explicit => {
            let (hw, _) = cotan_weights(region_pos, region_topo);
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
