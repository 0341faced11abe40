//! Seam kink repair and rim sharpening (additions to DESIGN §2.8, after the tangential
//! relaxation).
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
//!
//! The other side, [`sharpen_rim`], runs first: a rim whose 95th percentile stays below
//! [`SHARPEN_TARGET`] of the reference is a blurred band where the pattern's creases stop (the
//! bricks' rims: 7.3° median but 28.5° at the 95th percentile, against the truth's 1.4° and
//! 35.8°). The reconstruction rounds creases off and the heights' ramp (heights.rs) gives the
//! first ring only 1/12 of its copied source height; the first ring takes back the least share
//! of the rest that lifts the rim to the target. With the truth's heights on the first ring
//! alone, our triangulation's bricks rim reaches 35.0°: the first ring decides the seam.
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

/// The reference dihedral angle (degrees): the [`REFERENCE_PERCENTILE`] of the region's own
/// edges within [`REFERENCE_RINGS`] rings of the loop; `None` without such edges. The region
/// never moves, so one reference serves [`sharpen_rim`], [`repair_seam_kinks`] and the report.
pub fn reference_dihedral(d: &SeamDomain<'_>, x: &[Vec3]) -> Option<f64> {
    let nr = d.n_region;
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
            if let Some((angle, f, g)) = dihedral(d, x, h)
                && region_face(f)
                && region_face(g)
            {
                reference.push(angle);
            }
        }
    }
    percentile(&mut reference, REFERENCE_PERCENTILE)
}

/// The `p` quantile (nearest rank) of `values`, `None` when empty.
fn percentile(values: &mut [f64], p: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    values.sort_by(|a, b| a.total_cmp(b));
    Some(values[((values.len() - 1) as f64 * p).round() as usize])
}

/// The rim edges' dihedral angles (each loop edge between a region and a fill face once).
fn rim_dihedrals(d: &SeamDomain<'_>, x: &[Vec3]) -> Vec<(f64, u32, u32)> {
    let nr = d.n_region;
    let region_face = |f: u32| (f as usize) < d.n_region_faces;
    let mut out = Vec::new();
    for &l in d.hole_loop {
        for h in d.topo.outgoing(l) {
            let u = d.topo.to(h);
            // each loop edge once (from its lower end)
            if (u as usize) >= nr || d.ring[u as usize] != 0 || u < l {
                continue;
            }
            let Some((angle, f, g)) = dihedral(d, x, h) else { continue };
            // a rim edge has the region on one side and the fill on the other
            if region_face(f) != region_face(g) {
                out.push((angle, f, g));
            }
        }
    }
    out
}

/// The rim's [`REFERENCE_PERCENTILE`] dihedral angle, `None` without rim edges.
pub fn rim_percentile(d: &SeamDomain<'_>, x: &[Vec3]) -> Option<f64> {
    let mut a: Vec<f64> = rim_dihedrals(d, x).into_iter().map(|r| r.0).collect();
    percentile(&mut a, REFERENCE_PERCENTILE)
}

/// Bisection steps of [`sharpen_rim`]'s strength.
const SHARPEN_STEPS: usize = 12;
/// Share of the reference that [`sharpen_rim`] lifts a smooth rim to. A hole cut into the
/// truths' surfaces has a rim whose 95th percentile is 0.97 of this reference in the median
/// (0.92 at the lower quartile, 54 holes of `bench/cut_holes.py` and the public cases); 1.0
/// sharpened the public cylinder past its truth (+3.1°).
const SHARPEN_TARGET: f64 = 0.95;

/// The other side of the repair: a rim *smoother* than the surface around it (its
/// [`REFERENCE_PERCENTILE`] dihedral below the region's, [`reference_dihedral`]) shows as a
/// blurred band where the pattern's creases stop at the loop. The first fill ring moves by
/// `s·sharpen[v]` (the part of the copied source heights that the heights' ramp withheld, see
/// heights.rs), with the smallest `s ∈ [0, 1]` that lifts the rim's percentile to
/// [`SHARPEN_TARGET`] of `reference` ([`reference_dihedral`]; bisection to 2⁻¹²; `s = 1` when
/// even the full copy does not get there). Returns `s` (0: the rim was not smoother than the
/// target).
pub fn sharpen_rim(d: &SeamDomain<'_>, x: &mut [Vec3], sharpen: &[Vec3], reference: f64) -> f64 {
    let Some(now) = rim_percentile(d, x) else { return 0.0 };
    let target = SHARPEN_TARGET * reference;
    if now >= target {
        return 0.0;
    }
    let first_ring: Vec<usize> = (d.n_region..x.len())
        .filter(|&v| d.ring[v] == 1 && sharpen[v] != Vec3::zeros())
        .collect();
    if first_ring.is_empty() {
        return 0.0;
    }
    let base: Vec<Vec3> = first_ring.iter().map(|&v| x[v]).collect();
    let at = |x: &mut [Vec3], s: f64| -> f64 {
        for (i, &v) in first_ring.iter().enumerate() {
            x[v] = base[i] + sharpen[v] * s;
        }
        rim_percentile(d, x).unwrap_or(target)
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    if at(x, hi) <= target {
        return hi;
    }
    for _ in 0..SHARPEN_STEPS {
        let mid = 0.5 * (lo + hi);
        if at(x, mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    at(x, hi);
    hi
}

/// Repairs the rim kinks of the fill in `x` against `limit`, the reference dihedral angle
/// ([`reference_dihedral`]; see the module documentation). Returns the number of rim edges
/// above it (the kinks).
pub fn repair_seam_kinks(d: &SeamDomain<'_>, x: &mut [Vec3], limit: f64) -> Result<usize, FairError> {
    let (nr, nd) = (d.n_region, x.len());
    let region_face = |f: u32| (f as usize) < d.n_region_faces;

    // Pull weights of the first ring from the kinked rim edges, then the second ring's.
    let mut w = vec![0.0f64; nd];
    let mut kinks = 0;
    for (angle, f, g) in rim_dihedrals(d, x) {
        if angle <= limit {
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
    if kinks == 0 {
        return Ok(kinks);
    }
    for r in 2..=BAND_RINGS {
        let taper = 1.0 - (r - 1) as f64 / BAND_RINGS as f64;
        for v in nr..nd {
            if d.ring[v] == r {
                let m = d
                    .topo
                    .neighbors(v as u32)
                    .into_iter()
                    .filter(|&u| d.ring[u as usize] == r - 1)
                    .map(|u| w[u as usize])
                    .fold(0.0, f64::max);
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
    Ok(kinks)
}

#[cfg(test)]
mod tests {
    use super::{SeamDomain, repair_seam_kinks, sharpen_rim};
    use crate::mesh::Vec3;
    use crate::mesh::generate::triangular_lattice;
    use crate::mesh::topology::Topology;

    /// A lattice domain: the faces within 7 of the centre are the fill (vertices renumbered
    /// after the region's), with the region's heights `z(x, y)`.
    struct Disk {
        positions: Vec<Vec3>,
        faces: Vec<[u32; 3]>,
        n_region_faces: usize,
        topo: Topology,
        nr: usize,
        hole_loop: Vec<u32>,
        ring: Vec<usize>,
    }

    impl Disk {
        fn new(z: impl Fn(f64, f64) -> f64) -> Disk {
            let lattice = triangular_lattice(30.0, 30.0, 1.0);
            let c = Vec3::new(15.0, 15.0, 0.0);
            let in_fill = |f: &[u32; 3]| (f.iter().map(|&v| lattice.positions[v as usize]).sum::<Vec3>() / 3.0 - c).norm() < 7.0;
            let n = lattice.positions.len();
            // a vertex is a fill vertex when every face around it is a fill face
            let mut touches_region = vec![false; n];
            let mut touches_fill = vec![false; n];
            for f in &lattice.faces {
                for &v in f {
                    if in_fill(f) {
                        touches_fill[v as usize] = true
                    } else {
                        touches_region[v as usize] = true
                    }
                }
            }
            let fill_vertex: Vec<bool> = (0..n).map(|v| touches_fill[v] && !touches_region[v]).collect();
            let mut new_index = vec![0u32; n];
            let mut old_index = Vec::new();
            let mut positions = Vec::new();
            for pass in [false, true] {
                for v in 0..n {
                    if fill_vertex[v] == pass {
                        new_index[v] = positions.len() as u32;
                        old_index.push(v);
                        let p = lattice.positions[v];
                        positions.push(Vec3::new(p.x, p.y, if pass { 0.0 } else { z(p.x, p.y) }));
                    }
                }
            }
            let nr = fill_vertex.iter().filter(|&&f| !f).count();
            let mut faces: Vec<[u32; 3]> = lattice
                .faces
                .iter()
                .filter(|f| !in_fill(f))
                .map(|f| f.map(|v| new_index[v as usize]))
                .collect();
            let n_region_faces = faces.len();
            faces.extend(
                lattice
                    .faces
                    .iter()
                    .filter(|f| in_fill(f))
                    .map(|f| f.map(|v| new_index[v as usize])),
            );
            let topo = Topology::build(positions.len(), &faces).expect("manifold");
            let hole_loop: Vec<u32> = (0..nr as u32).filter(|&v| touches_fill[old_index[v as usize]]).collect();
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
            Disk {
                positions,
                faces,
                n_region_faces,
                topo,
                nr,
                hole_loop,
                ring,
            }
        }

        fn domain(&self) -> SeamDomain<'_> {
            SeamDomain {
                faces: &self.faces,
                n_region_faces: self.n_region_faces,
                topo: &self.topo,
                n_region: self.nr,
                hole_loop: &self.hole_loop,
                ring: &self.ring,
            }
        }
    }

    fn rim_max(d: &SeamDomain<'_>, x: &[Vec3]) -> f64 {
        super::rim_dihedrals(d, x).iter().map(|r| r.0).fold(0.0, f64::max)
    }

    fn assert_only_rings_moved(disk: &Disk, before: &[Vec3], after: &[Vec3], rings: std::ops::RangeInclusive<usize>) {
        for v in 0..after.len() {
            if v < disk.nr || !rings.contains(&disk.ring[v]) {
                assert_eq!(
                    after[v].map(f64::to_bits),
                    before[v].map(f64::to_bits),
                    "vertex {v} (ring {}) moved",
                    disk.ring[v]
                );
            }
        }
    }

    /// A flat lattice whose disk of fill faces was lifted by 0.5 (a step at the rim): every rim
    /// edge is a kink against the flat surroundings, the repair spreads the step over the first
    /// two fill rings, and nothing else moves.
    #[test]
    fn a_stepped_fill_is_faired_at_the_rim_only() {
        let disk = Disk::new(|_, _| 0.0);
        let mut positions = disk.positions.clone();
        for p in &mut positions[disk.nr..] {
            p.z = 0.5;
        }
        let d = disk.domain();
        let before = positions.clone();
        let mut x = positions.clone();
        let limit = super::reference_dihedral(&d, &x).expect("region edges");
        assert!(limit < 1e-6, "flat surroundings: limit {limit}");
        let kinks = repair_seam_kinks(&d, &mut x, limit).expect("repair");
        assert!(kinks > 20, "every rim edge is a kink, got {kinks}");
        let (b, a) = (rim_max(&d, &before), rim_max(&d, &x));
        assert!(a < 0.5 * b, "rim dihedral {b:.1}° → {a:.1}°");
        assert_only_rings_moved(&disk, &before, &x, 1..=2);
        // a rim sharper than its surroundings is no case for sharpening
        let withheld = vec![Vec3::z(); x.len()];
        let mut y = before.clone();
        assert_eq!(sharpen_rim(&d, &mut y, &withheld, limit), 0.0);
        assert!(
            y.iter().zip(&before).all(|(a, b)| a.map(f64::to_bits) == b.map(f64::to_bits)),
            "sharpening a sharp rim moved a vertex"
        );
    }

    /// A flat disk and fill inside a circular crease about a ring out (a cone beyond r = 8.5): the
    /// rim (0°) is smoother than the crease around it. Sharpening along a lift of the first
    /// fill ring finds the least share of it that brings the rim's 95th percentile to 0.95 of
    /// the region's; it moves the first ring only, along its share; a lift too small to get
    /// there is taken whole.
    #[test]
    fn a_smooth_rim_in_creased_surroundings_is_sharpened_to_the_reference() {
        let cone = |x: f64, y: f64| 0.5 * (((x - 15.0).powi(2) + (y - 15.0).powi(2)).sqrt() - 8.5).max(0.0);
        let disk = Disk::new(cone);
        let d = disk.domain();
        let before = disk.positions.clone();
        let reference = super::reference_dihedral(&d, &before).expect("region edges");
        let rim = super::rim_percentile(&d, &before).expect("rim edges");
        assert!(
            reference > 10.0 && rim < 0.5 * reference,
            "rim {rim:.1}° against the crease's {reference:.1}°"
        );
        let lift = |h: f64| -> Vec<Vec3> {
            (0..before.len())
                .map(|v| {
                    if v >= disk.nr && disk.ring[v] == 1 {
                        Vec3::z() * h
                    } else {
                        Vec3::zeros()
                    }
                })
                .collect()
        };
        let target = super::SHARPEN_TARGET * reference;
        let withheld = lift(1.0);
        let mut x = before.clone();
        let s = sharpen_rim(&d, &mut x, &withheld, reference);
        assert!(s > 0.0 && s < 1.0, "strength {s}");
        let after = super::rim_percentile(&d, &x).expect("rim edges");
        assert!(after >= target, "rim {after:.2}° against the target {target:.2}°");
        // the least strength, to the bisection's resolution
        let mut y = before.clone();
        for v in disk.nr..y.len() {
            y[v] += withheld[v] * (s - 1e-3);
        }
        assert!(super::rim_percentile(&d, &y).expect("rim edges") < target, "a weaker lift would do");
        assert_only_rings_moved(&disk, &before, &x, 1..=1);
        for v in disk.nr..x.len() {
            assert!(
                (x[v] - (before[v] + withheld[v] * s)).norm() < 1e-12,
                "vertex {v} moved along its share of the lift"
            );
        }
        let mut z = before.clone();
        assert_eq!(sharpen_rim(&d, &mut z, &lift(1e-4), reference), 1.0);
        assert!(super::rim_percentile(&d, &z).expect("rim edges") < target);
    }
}
