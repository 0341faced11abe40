//! Relief heights after the reconstruction (additions to DESIGN §2.8).
//!
//! The synthesized Laplacians integrate into relief that is blurred and, on average, lower
//! than the surroundings' (a patchwork of sources from different phases partly cancels), with
//! the odd spike where many neighbours copied the same curvature. Two corrections act on the
//! fill's heights above S, along S's normal (the tangential layout stays the reconstruction's):
//! 1. [`copy_source_heights`]: each hole vertex takes the height of the exemplar vertex its
//!    signature matched (the synthesis' source), so features keep their exemplars' sharpness;
//! 2. [`match_relief_heights`]: the heights are quantile-matched to the exemplar region's
//!    (histogram matching as in Heeger & Bergen's texture synthesis).
//!
//! Both keep the shape and the seam the same way:
//! - the change is centred (its mean over the fill is zero), so the low frequencies stay
//!   where the drift control of the reconstruction put them (matching the mean too sank or
//!   lifted whole fills on the scans: mean drift_rms on 15 scan holes 0.454 → 0.535; copying
//!   uncentred sank the bunny's fill, drift_rms 0.87 → 1.31);
//! - the change ramps in from zero at the loop to full strength one window inside the hole,
//!   so the rows of the fill next to the original surface do not step (without the ramp the
//!   cylinder's seam angle rose by 10°).

use crate::mesh::Vec3;
use crate::mesh::topology::Topology;

/// Halving steps that smooth the copied height changes over each vertex's ring before they
/// apply. On 35 + 15 holes: 0 steps, mean pattern ratio 0.848, detail_hp 0.925, noise-band
/// fill 1.85× as rough as its surroundings; 2 steps 0.854 / 0.920 / 1.2×; 4 steps 0.854 /
/// 0.915 / 1.08× with one more scan hole above smooth + 0.1.
const COPY_SMOOTHING_STEPS: usize = 2;

/// What both corrections read: the domain's S and O positions (region vertices
/// `0..n_region`, then the fill), S's vertex normals, the domain's topology, each vertex's
/// ring (edge distance from the hole loop through the fill; `usize::MAX` counts as beyond the
/// ramp), and the ramp's length in rings (0 = no ramp).
#[derive(Clone, Copy)]
pub struct HeightFrame<'a> {
    pub s: &'a [Vec3],
    pub o: &'a [Vec3],
    pub normals: &'a [Vec3],
    pub topo: &'a Topology,
    pub n_region: usize,
    pub ring: &'a [usize],
    pub ramp_rings: usize,
}

/// Moves each fill vertex `v ≥ n_region` of `x` along the S normal `normals[v]` toward the
/// height above S of its source `sources[v]` (a region vertex; `u32::MAX` or a fill vertex:
/// left alone), `(o − s)·n` there: by `β·(Δh_v − mean Δh)`, `β = min(1, ring / ramp_rings)`
/// with `ring` the vertex's ring, the changes `Δh` first smoothed
/// over the fill by [`COPY_SMOOTHING_STEPS`] halving steps. Returns the RMS height change and,
/// per domain vertex, the part of its change that the ramp withheld, `(1 − β)·(Δh_v − mean Δh)`
/// along the normal (zero in the region; what seam.rs's `sharpen_rim` may add back).
pub fn copy_source_heights(frame: &HeightFrame<'_>, x: &mut [Vec3], sources: &[u32]) -> (f64, Vec<Vec3>) {
    let HeightFrame {
        s,
        o,
        normals,
        topo,
        n_region,
        ring,
        ramp_rings,
    } = *frame;
    let nd = x.len();
    let height = |p: &[Vec3], v: usize| (p[v] - s[v]).dot(&normals[v]);
    let mut dh: Vec<Option<f64>> = (n_region..nd)
        .map(|v| {
            let src = sources[v] as usize;
            (src < n_region).then(|| height(o, src) - height(x, v))
        })
        .collect();
    // Neighbours copied from different sources differ in height at the vertex scale (speckle:
    // the noise-band fill came out 1.85× rougher than its surroundings, mean |z − ring mean|);
    // a few halving steps toward the ring's mean change leave features alone (1.2×).
    for _ in 0..COPY_SMOOTHING_STEPS {
        let prev = dh.clone();
        for (i, d) in dh.iter_mut().enumerate() {
            let Some(d) = d else { continue };
            let (sum, count) = topo
                .neighbors((n_region + i) as u32)
                .into_iter()
                .filter_map(|u| (u as usize).checked_sub(n_region).and_then(|j| prev[j]))
                .fold((0.0, 0usize), |(a, c), p| (a + p, c + 1));
            if count > 0 {
                *d = 0.5 * *d + 0.5 * sum / count as f64;
            }
        }
    }
    let (sum, count) = dh.iter().flatten().fold((0.0, 0usize), |(a, c), d| (a + d, c + 1));
    let mut withheld = vec![Vec3::zeros(); nd];
    if count == 0 {
        return (0.0, withheld);
    }
    let mean = sum / count as f64;
    let mut change2 = 0.0;
    for (i, d) in dh.iter().enumerate() {
        let Some(d) = d else { continue };
        let v = n_region + i;
        let beta = ramp(ring[v], ramp_rings);
        let step = beta * (d - mean);
        x[v] += normals[v] * step;
        withheld[v] = normals[v] * ((1.0 - beta) * (d - mean));
        change2 += step * step;
    }
    ((change2 / count as f64).sqrt(), withheld)
}

/// `min(1, ring / ramp_rings)` (1 without a ramp).
fn ramp(ring: usize, ramp_rings: usize) -> f64 {
    if ramp_rings == 0 {
        1.0
    } else {
        ring.min(ramp_rings) as f64 / ramp_rings as f64
    }
}

/// Moves each fill vertex `v ≥ n_region` of `x` along the S normal `normals[v]` so that the
/// fill's heights `(x − s)·n` follow the distribution of the exemplar heights `(o − s)·n` over
/// the region vertices with `exemplar[v]`, centred on the fill's mean; the change is scaled by
/// `min(1, ring / ramp_rings)`.
/// Deterministic: ties are broken by vertex index. Returns the RMS height change.
pub fn match_relief_heights(frame: &HeightFrame<'_>, x: &mut [Vec3], exemplar: &[bool]) -> f64 {
    let HeightFrame {
        s,
        o,
        normals,
        n_region,
        ring,
        ramp_rings,
        ..
    } = *frame;
    let nd = x.len();
    let mut ex: Vec<f64> = (0..n_region)
        .filter(|&v| exemplar[v])
        .map(|v| (o[v] - s[v]).dot(&normals[v]))
        .collect();
    if ex.is_empty() || nd == n_region {
        return 0.0;
    }
    ex.sort_by(|a, b| a.total_cmp(b));
    let mut fill: Vec<(f64, usize)> = (n_region..nd).map(|v| ((x[v] - s[v]).dot(&normals[v]), v)).collect();
    fill.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let (ne, m) = (ex.len(), fill.len());
    let shift = fill.iter().map(|f| f.0).sum::<f64>() / m as f64 - ex.iter().sum::<f64>() / ne as f64;
    let mut change2 = 0.0;
    for (rank, &(h, v)) in fill.iter().enumerate() {
        // the exemplars' height at this rank's quantile, linearly interpolated
        let q = ((rank as f64 + 0.5) / m as f64 * ne as f64 - 0.5).clamp(0.0, (ne - 1) as f64);
        let i0 = q.floor() as usize;
        let i1 = (i0 + 1).min(ne - 1);
        let f = q - i0 as f64;
        let target = ex[i0] * (1.0 - f) + ex[i1] * f + shift;
        let dh = ramp(ring[v], ramp_rings) * (target - h);
        x[v] += normals[v] * dh;
        change2 += dh * dh;
    }
    (change2 / m as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate::square_grid;

    /// A plane grid whose inner disk is the "fill": the exemplar ring carries heights
    /// `sin`-distributed, the fill the same pattern at half the amplitude plus an offset.
    #[test]
    fn fill_heights_take_the_exemplar_distribution_and_keep_their_mean() {
        let m = square_grid(40, 40, 1.0);
        let n = m.positions.len();
        let centre = Vec3::new(20.0, 20.0, 0.0);
        // renumber: region (outside radius 10) first, then fill
        let inside: Vec<bool> = m.positions.iter().map(|p| (p - centre).norm() < 10.0).collect();
        let mut order: Vec<usize> = (0..n).filter(|&v| !inside[v]).collect();
        let n_region = order.len();
        order.extend((0..n).filter(|&v| inside[v]));
        let mut new_of = vec![0u32; n];
        for (i, &v) in order.iter().enumerate() {
            new_of[v] = i as u32;
        }
        let faces: Vec<[u32; 3]> = m.faces.iter().map(|f| f.map(|v| new_of[v as usize])).collect();
        let topo = Topology::build(n, &faces).unwrap();
        let s: Vec<Vec3> = order.iter().map(|&v| m.positions[v]).collect();
        let height = |p: &Vec3| (p.x * 0.7).sin() * (p.y * 0.9).cos();
        let o: Vec<Vec3> = s.iter().map(|p| p + Vec3::z() * height(p)).collect();
        let mut x: Vec<Vec3> = s.iter().map(|p| p + Vec3::z() * (0.5 * height(p) + 0.2)).collect();
        let normals = vec![Vec3::z(); n];
        let ring = vec![0; n]; // no ramp
        let exemplar: Vec<bool> = (0..n).map(|v| v < n_region).collect();
        let before: Vec<Vec3> = x.clone();
        let frame = HeightFrame {
            s: &s,
            o: &o,
            normals: &normals,
            topo: &topo,
            n_region,
            ring: &ring,
            ramp_rings: 0,
        };
        let rms = match_relief_heights(&frame, &mut x, &exemplar);
        assert!(rms > 0.1, "the half-amplitude fill must change, rms {rms}");
        let h: Vec<f64> = (n_region..n).map(|v| x[v].z - s[v].z).collect();
        let mean = h.iter().sum::<f64>() / h.len() as f64;
        let mean_before = (n_region..n).map(|v| before[v].z - s[v].z).sum::<f64>() / h.len() as f64;
        assert!((mean - mean_before).abs() < 1e-2, "mean kept: {mean_before} → {mean}");
        let std = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
        };
        let ex: Vec<f64> = (0..n_region).map(|v| o[v].z - s[v].z).collect();
        assert!(
            (std(&h) / std(&ex) - 1.0).abs() < 0.05,
            "spread matched: {} vs {}",
            std(&h),
            std(&ex)
        );
        // heights keep their order (a monotone map)
        for a in n_region..n {
            for b in n_region..n {
                if before[a].z - s[a].z < before[b].z - s[b].z - 1e-12 {
                    assert!(x[a].z - s[a].z <= x[b].z - s[b].z + 1e-12);
                }
            }
        }
        // only heights change, and the region is untouched
        for v in 0..n {
            assert_eq!((x[v].x, x[v].y), (before[v].x, before[v].y));
            if v < n_region {
                assert_eq!(x[v], before[v]);
            }
        }
    }

    /// A flat `cells × cells` grid split into a strip: the region is rows `0..=last_region_row`
    /// (grid vertices are numbered row by row, so they come first), the fill the rows above,
    /// the loop the region's last row, so a fill vertex's ring is its row minus that row.
    /// Returns (mesh, topology, n_region, ring).
    fn strip(cells: usize, last_region_row: usize) -> (crate::mesh::Mesh, Topology, usize, Vec<usize>) {
        let m = square_grid(cells, cells, 1.0);
        let n = m.positions.len();
        let topo = Topology::build(n, &m.faces).unwrap();
        let row = |v: usize| m.positions[v].y.round() as usize;
        let n_region = (0..n).filter(|&v| row(v) <= last_region_row).count();
        assert!((0..n_region).all(|v| row(v) <= last_region_row), "grid numbers rows first");
        let ring = (0..n)
            .map(|v| if v < n_region { usize::MAX } else { row(v) - last_region_row })
            .collect();
        (m, topo, n_region, ring)
    }

    #[test]
    fn copied_heights_follow_the_sources_up_to_the_mean() {
        // region rows 0..=2, fill rows 3..=9; every fill vertex copies the region vertex two
        // rows below the loop's row in its column
        let (m, topo, n_region, ring) = strip(9, 2);
        let n = m.positions.len();
        let s = m.positions.clone();
        let h = |v: usize| (m.positions[v].x * 0.5).sin();
        let o: Vec<Vec3> = (0..n).map(|v| s[v] + Vec3::z() * if v < n_region { h(v) } else { 0.0 }).collect();
        let sources: Vec<u32> = (0..n).map(|v| if v < n_region { u32::MAX } else { (v % 10) as u32 }).collect();
        let mut x: Vec<Vec3> = s.iter().map(|p| p + Vec3::z() * 0.3).collect();
        let normals = vec![Vec3::z(); n];
        let frame = HeightFrame {
            s: &s,
            o: &o,
            normals: &normals,
            topo: &topo,
            n_region,
            ring: &ring,
            ramp_rings: 0,
        };
        let x0 = x.clone();
        let (rms, withheld) = copy_source_heights(&frame, &mut x, &sources);
        assert!(rms > 0.3, "heights changed: {rms}");
        assert!(withheld.iter().all(|w| *w == Vec3::zeros()), "no ramp, nothing withheld");
        // with a ramp over 4 rings, what the ramp applies and what it withholds add up to the
        // full change, and the withheld share is (1 − ring/4) of it
        let mut ramped = x0.clone();
        let (_, withheld) = copy_source_heights(&HeightFrame { ramp_rings: 4, ..frame }, &mut ramped, &sources);
        for v in n_region..n {
            let full = x[v] - x0[v];
            assert!(
                (ramped[v] - x0[v] + withheld[v] - full).norm() < 1e-12,
                "vertex {v}: applied + withheld = full"
            );
            let share = 1.0 - (ring[v].min(4) as f64) / 4.0;
            assert!(
                (withheld[v] - full * share).norm() < 1e-12,
                "vertex {v} (ring {}): withheld share {share}",
                ring[v]
            );
        }
        assert!(
            (0..n_region).all(|v| withheld[v] == Vec3::zeros()),
            "nothing withheld in the region"
        );
        // without a ramp: the fill's heights follow its sources' (smoothed over the ring), and
        // their mean stays where it was
        let hf: Vec<f64> = (n_region..n).map(|v| x[v].z).collect();
        let hs: Vec<f64> = (n_region..n).map(|v| h(v % 10)).collect();
        let mean = |a: &[f64]| a.iter().sum::<f64>() / a.len() as f64;
        assert!((mean(&hf) - 0.3).abs() < 1e-12, "mean height kept: {}", mean(&hf));
        let (mf, ms) = (mean(&hf), mean(&hs));
        let cov: f64 = hf.iter().zip(&hs).map(|(a, b)| (a - mf) * (b - ms)).sum();
        let norm = |a: &[f64], m: f64| a.iter().map(|x| (x - m).powi(2)).sum::<f64>().sqrt();
        let corr = cov / (norm(&hf, mf) * norm(&hs, ms));
        assert!(corr > 0.98, "heights follow the sources: correlation {corr}");
        for v in n_region..n {
            assert_eq!((x[v].x, x[v].y), (s[v].x, s[v].y), "only heights change");
        }
        for v in 0..n_region {
            assert_eq!(x[v], s[v] + Vec3::z() * 0.3, "region untouched");
        }
    }

    #[test]
    fn copies_from_alternating_sources_do_not_speckle() {
        // every other fill vertex copies a high source, the rest a low one
        let (m, topo, n_region, ring) = strip(12, 1);
        let n = m.positions.len();
        let s = m.positions.clone();
        let o: Vec<Vec3> = (0..n).map(|v| s[v] + Vec3::z() * if v == 0 { 1.0 } else { 0.0 }).collect();
        let sources: Vec<u32> = (0..n)
            .map(|v| {
                if v < n_region {
                    u32::MAX
                } else if v % 2 == 0 {
                    0
                } else {
                    1
                }
            })
            .collect();
        let mut x = s.clone();
        let normals = vec![Vec3::z(); n];
        let frame = HeightFrame {
            s: &s,
            o: &o,
            normals: &normals,
            topo: &topo,
            n_region,
            ring: &ring,
            ramp_rings: 0,
        };
        copy_source_heights(&frame, &mut x, &sources);
        let spread = |pick: usize| -> f64 {
            let z: Vec<f64> = (n_region..n).filter(|v| v % 2 == pick).map(|v| x[v].z).collect();
            z.iter().sum::<f64>() / z.len() as f64
        };
        let contrast = spread(0) - spread(1);
        assert!(
            contrast > 0.0 && contrast < 0.5,
            "high and low copies pulled together: contrast {contrast} (unsmoothed 1)"
        );
    }

    #[test]
    fn the_ramp_leaves_the_first_ring_nearly_in_place() {
        // region rows 0..=1, fill rows beyond; ramp of 4 rings
        let (m, topo, n_region, ring) = strip(10, 1);
        let n = m.positions.len();
        let row = |v: usize| m.positions[v].y.round() as usize;
        let s = m.positions.clone();
        let o: Vec<Vec3> = s
            .iter()
            .enumerate()
            .map(|(v, p)| p + Vec3::z() * if v % 2 == 0 { 1.0 } else { -1.0 })
            .collect();
        let mut x = s.clone();
        let exemplar = vec![true; n];
        let normals = vec![Vec3::z(); n];
        let frame = HeightFrame {
            s: &s,
            o: &o,
            normals: &normals,
            topo: &topo,
            n_region,
            ring: &ring,
            ramp_rings: 4,
        };
        match_relief_heights(&frame, &mut x, &exemplar);
        let max_dz = |r: usize| (0..n).filter(|&v| row(v) == r).map(|v| (x[v].z - s[v].z).abs()).fold(0.0, f64::max);
        assert!(max_dz(2) <= 0.25 + 1e-12, "first fill ring moves at most a quarter: {}", max_dz(2));
        assert!(max_dz(6) > 0.5, "beyond the ramp the full correction applies: {}", max_dz(6));
    }
}
