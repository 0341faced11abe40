//! Seam kink repair (an addition to DESIGN §2.8, after the tangential relaxation).
//!
//! A hole-rim edge is a visible seam when its dihedral angle exceeds what the surface itself
//! shows near the hole. The reference is the 95th percentile of the dihedral angles over the
//! region's edges within [`REFERENCE_RINGS`] rings of the loop. A rim edge above it pulls the
//! fill vertices of its fill-side triangle toward a bi-Laplacian fairing of the first
//! [`BAND_RINGS`] fill rings, with the loop and its outer ring fixed (tangent continuity with the
//! original surface). The pull is `w = min(1, GAIN·(θ − θ_ref)/θ)`. The second ring follows
//! with half the largest weight of its first-ring neighbours, so that the band does not step.
//! Rim edges at or below the reference, and the region, are left alone.
//!
//! Measured on the 35 patterned and 15 scan holes of `bench/cut_holes.py`: rim seams more than
//! 3° above the truth's went from 6 to 2 (public noise-band +3.9° → +2.5°, dragon +3.3° →
//! +1.1°, igea +6.0° → +2.8°). Seams more than 3° below it stayed at the same 11 holes.
//! Pattern, detail and drift means were unchanged to three decimals. A full pull (`w = 1`)
//! over-smoothed: 14 holes fell more than 3° below, including the public bunny (−6.0°) and
//! random-domes. README, Decisions.

use super::fair::{FairError, fair_patch};
use crate::mesh::Vec3;
use crate::mesh::topology::{NONE, Topology};

/// Rings of the region around the loop whose edges give the reference dihedral angle.
const REFERENCE_RINGS: usize = 3;
/// Percentile of the region's dihedral angles a rim edge may reach.
const REFERENCE_PERCENTILE: f64 = 0.95;
/// Gain of the pull toward the faired band.
const GAIN: f64 = 3.0;
/// Fill rings the fairing moves.
const BAND_RINGS: usize = 2;

/// What the repair found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeamRepair {
    /// The reference dihedral angle, degrees.
    pub limit_deg: f64,
    /// Rim edges above it.
    pub kinks: usize,
}

/// The domain as the repair reads it: vertices `0..n_region` are the original region (never
/// moved), the rest the fill; faces `0..n_region_faces` are the region's; `ring[v]` is a fill
/// vertex's edge distance from the loop (0 on the loop, `usize::MAX` in the region).
pub struct SeamDomain<'a> {
    pub faces: &'a [[u32; 3]],
    pub n_region_faces: usize,
    pub topo: &'a Topology,
    pub n_region: usize,
    pub hole_loop: &'a [u32],
    pub ring: &'a [usize],
}

fn face_normal(x: &[Vec3], f: [u32; 3]) -> Vec3 {
    let [a, b, c] = f.map(|i| x[i as usize]);
    let n = (b - a).cross(&(c - a));
    let l = n.norm();
    if l > 0.0 { n / l } else { n }
}

/// Dihedral angle (degrees, 0 = flat) across half-edge `h`, with its two faces; `None` on the
/// boundary.
fn dihedral(d: &SeamDomain<'_>, x: &[Vec3], h: u32) -> Option<(f64, u32, u32)> {
    let o = d.topo.opposite(h);
    if o == NONE {
        return None;
    }
    let (f, g) = (d.topo.face_of(h), d.topo.face_of(o));
    let c = face_normal(x, d.faces[f as usize]).dot(&face_normal(x, d.faces[g as usize]));
    Some((c.clamp(-1.0, 1.0).acos().to_degrees(), f, g))
}

/// Repairs the rim kinks of the fill in `x` (see the module documentation).
pub fn repair_seam_kinks(d: &SeamDomain<'_>, x: &mut [Vec3]) -> Result<SeamRepair, FairError> {
    let (nr, nd) = (d.n_region, x.len());
    let region_face = |f: u32| (f as usize) < d.n_region_faces;
    // Region rings from the loop.
    let mut region_ring = vec![usize::MAX; nr];
    let mut queue = std::collections::VecDeque::new();
    for &l in d.hole_loop {
        region_ring[l as usize] = 0;
        queue.push_back(l);
    }
    while let Some(v) = queue.pop_front() {
        if region_ring[v as usize] >= REFERENCE_RINGS {
            continue;
        }
        for u in d.topo.neighbors(v) {
            if (u as usize) < nr && region_ring[u as usize] == usize::MAX {
                region_ring[u as usize] = region_ring[v as usize] + 1;
                queue.push_back(u);
            }
        }
    }
    let mut reference: Vec<f64> = Vec::new();
    for v in 0..nr as u32 {
        if region_ring[v as usize] == usize::MAX {
            continue;
        }
        for h in d.topo.outgoing(v) {
            let u = d.topo.to(h);
            if (u as usize) >= nr || u < v || region_ring[u as usize] == usize::MAX {
                continue;
            }
            if let Some((angle, f, g)) = dihedral(d, x, h) {
                if region_face(f) && region_face(g) {
                    reference.push(angle);
                }
            }
        }
    }
    if reference.is_empty() {
        return Ok(SeamRepair { limit_deg: f64::INFINITY, kinks: 0 });
    }
    reference.sort_by(|a, b| a.total_cmp(b));
    let limit = reference[((reference.len() - 1) as f64 * REFERENCE_PERCENTILE).round() as usize];

    // Pull weights of the first ring from the kinked rim edges, then the second ring's.
    let mut w = vec![0.0f64; nd];
    let mut kinks = 0;
    for &l in d.hole_loop {
        for h in d.topo.outgoing(l) {
            let u = d.topo.to(h);
            // each loop edge once (from its lower end)
            if (u as usize) >= nr || d.ring[u as usize] != 0 || u < l {
                continue;
            }
            let Some((angle, f, g)) = dihedral(d, x, h) else { continue };
            // a rim edge has the region on one side and the fill on the other
            if region_face(f) == region_face(g) || angle <= limit {
                continue;
            }
            kinks += 1;
            let pull = (GAIN * (angle - limit) / angle).min(1.0);
            let fill_face = if region_face(f) { g } else { f };
            for v in d.faces[fill_face as usize] {
                if (v as usize) >= nr {
                    w[v as usize] = w[v as usize].max(pull);
                }
            }
        }
    }
    if kinks == 0 {
        return Ok(SeamRepair { limit_deg: limit, kinks });
    }
    for r in 2..=BAND_RINGS {
        let taper = 1.0 - (r - 1) as f64 / BAND_RINGS as f64;
        for v in nr..nd {
            if d.ring[v] == r {
                let m = d.topo.neighbors(v as u32).into_iter().filter(|&u| d.ring[u as usize] == r - 1).map(|u| w[u as usize]).fold(0.0, f64::max);
                w[v] = w[v].max(m * taper);
            }
        }
    }
    let free: Vec<bool> = (0..nd).map(|v| v >= nr && (1..=BAND_RINGS).contains(&d.ring[v])).collect();
    let mut faired = x.to_vec();
    fair_patch(&mut faired, d.faces, &free)?;
    for v in nr..nd {
        if w[v] > 0.0 {
            let step = (faired[v] - x[v]) * w[v];
            x[v] += step;
        }
    }
    Ok(SeamRepair { limit_deg: limit, kinks })
}

#[cfg(test)]
mod tests {
    use super::{SeamDomain, repair_seam_kinks};
    use crate::mesh::Vec3;
    use crate::mesh::generate::triangular_lattice;
    use crate::mesh::topology::Topology;

    /// A flat lattice whose disk of fill faces was lifted by 0.5 (a step at the rim): every rim
    /// edge is a kink against the flat surroundings, the repair spreads the step over the first
    /// two fill rings, and nothing else moves.
    #[test]
    fn a_stepped_fill_is_faired_at_the_rim_only() {
        let lattice = triangular_lattice(30.0, 30.0, 1.0);
        let c = Vec3::new(15.0, 15.0, 0.0);
        let in_fill = |f: &[u32; 3]| (f.iter().map(|&v| lattice.positions[v as usize]).sum::<Vec3>() / 3.0 - c).norm() < 7.0;
        let n = lattice.positions.len();
        // a vertex is a fill vertex when every face around it is a fill face
        let mut touches_region = vec![false; n];
        let mut touches_fill = vec![false; n];
        for f in &lattice.faces {
            for &v in f {
                if in_fill(f) { touches_fill[v as usize] = true } else { touches_region[v as usize] = true }
            }
        }
        let fill_vertex: Vec<bool> = (0..n).map(|v| touches_fill[v] && !touches_region[v]).collect();
        let mut new_index = vec![0u32; n];
        let mut positions = Vec::new();
        for pass in [false, true] {
            for v in 0..n {
                if fill_vertex[v] == pass {
                    new_index[v] = positions.len() as u32;
                    positions.push(lattice.positions[v]);
                }
            }
        }
        let nr = fill_vertex.iter().filter(|&&f| !f).count();
        let mut faces: Vec<[u32; 3]> = lattice.faces.iter().filter(|f| !in_fill(f)).map(|f| f.map(|v| new_index[v as usize])).collect();
        let n_region_faces = faces.len();
        faces.extend(lattice.faces.iter().filter(|f| in_fill(f)).map(|f| f.map(|v| new_index[v as usize])));
        let topo = Topology::build(positions.len(), &faces).expect("manifold");
        let hole_loop: Vec<u32> = (0..nr as u32).filter(|&v| touches_fill[(0..n).find(|&o| new_index[o] == v).unwrap()]).collect();
        let mut ring = vec![usize::MAX; positions.len()];
        let mut queue: std::collections::VecDeque<u32> = hole_loop.iter().copied().collect();
        for &l in &hole_loop {
            ring[l as usize] = 0;
        }
        while let Some(v) = queue.pop_front() {
            for u in topo.neighbors(v) {
                if u as usize >= nr && ring[u as usize] == usize::MAX {
                    ring[u as usize] = ring[v as usize] + 1;
                    queue.push_back(u);
                }
            }
        }
        for p in &mut positions[nr..] {
            p.z = 0.5;
        }
        let d = SeamDomain { faces: &faces, n_region_faces, topo: &topo, n_region: nr, hole_loop: &hole_loop, ring: &ring };
        let rim_max = |x: &[Vec3]| {
            let mut m: f64 = 0.0;
            for &l in &hole_loop {
                for h in topo.outgoing(l) {
                    if let Some((a, f, g)) = super::dihedral(&d, x, h) {
                        if ((f as usize) < n_region_faces) != ((g as usize) < n_region_faces) {
                            m = m.max(a);
                        }
                    }
                }
            }
            m
        };
        let before = positions.clone();
        let mut x = positions.clone();
        let r = repair_seam_kinks(&d, &mut x).expect("repair");
        assert!(r.limit_deg < 1e-6, "flat surroundings: limit {}", r.limit_deg);
        assert!(r.kinks > 20, "every rim edge is a kink, got {}", r.kinks);
        let (b, a) = (rim_max(&before), rim_max(&x));
        assert!(a < 0.5 * b, "rim dihedral {b:.1}° → {a:.1}°");
        for v in 0..x.len() {
            if v < nr || ring[v] > 2 {
                assert_eq!(x[v].map(f64::to_bits), before[v].map(f64::to_bits), "vertex {v} (ring {}) moved", ring[v]);
            }
        }
    }
}
