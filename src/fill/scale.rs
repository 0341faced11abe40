//! The scale of the signature windows (DESIGN §2.3, §2.7; README, Decisions "Pattern scale").
//!
//! A window of n samples spaced one mean edge apart fits a pattern whose period is about n
//! edges, as on every public case (10–12 edges). A finer mesh of the same pattern, or a coarser
//! pattern on the same mesh, leaves part of the relief in the coarse surface S (its low-pass is
//! tied to the window) and windows that see half a feature. So the relief of the surroundings
//! (O − S along S's normal, with S at the default window) is read for a period: its radial
//! autocorrelation falls through zero at a lag that grows with the period, and a pattern shows
//! a deep negative lobe after it where a scan's broadband relief or a smooth shape does not.
//! When both say "a period longer than the window", the samples are spread to match it.

use crate::geometry::autocorrelation::radial_autocorrelation;
use crate::mesh::Vec3;

/// Autocorrelation bins, in mean edges.
const BIN_EDGES: f64 = 0.5;
/// Lags read, in mean edges (the zero lag of `bench/scales.py`'s 24-edge periods is 6.1–7.2).
const MAX_LAG_EDGES: f64 = 24.0;
/// How far below zero the correlation must fall for a crossing to count.
const CROSSING_EPS: f64 = 0.02;
/// At most this many sample points, at least half as many (every k-th region vertex, k =
/// ⌈n / SAMPLES⌉).
const SAMPLES: usize = 800;
/// The lobe is looked for up to this many times the zero lag (a cosine's radial mean, J0,
/// has its minimum at 1.6 times its first zero).
const LOBE_REACH: f64 = 3.0;
/// The zero-crossing lag, in mean edges, up to which the default spacing stays. The lag grows
/// with the period, by a factor that depends on the pattern's shape (0.38 periods for plane
/// ridges, 0.25–0.39 for `bench/scales.py`'s four patterns, 0.1 for the public bricks' sharp
/// grooves). On the public cases and the holes cut from their truths (periods of 10–12
/// edges) it is 1.2–4.5; on `bench/scales.py`'s periods of 18 and 24 edges 5.0–7.2.
pub const KNEE_EDGES: f64 = 5.0;
/// Spacing gained per edge of lag beyond the knee: `bench/scales.py`'s 24-edge periods (lag
/// 6.1–7.2) get 1.55–2.1; plane ridges of 24 edges (lag 9.1) get 3.
pub const SLOPE_PER_EDGE: f64 = 0.5;
/// Relief whose RMS is below this share of a mean edge is no pattern to read: the public
/// smooth sphere's tessellation leaves 0.04 (with a lag of 15.6 and a lobe of −0.20), the
/// public patterns have 0.21–0.47 and the scans 0.56–0.65.
pub const MIN_RELIEF_EDGES: f64 = 0.1;
/// The autocorrelation's minimum after the zero crossing (up to [`LOBE_REACH`] times its lag)
/// must be at most this for a pattern to be trusted. The patterns of `bench/scales.py` whose
/// lag passes the knee: −0.30 to −0.66; the scans (the public ones and the 12 holes of
/// `cut_holes.py --scans`), whose lags of 5.9–9.0 all pass it: −0.06 to −0.18.
pub const LOBE_MAX: f64 = -0.25;
/// The largest automatic spacing, in mean edges.
pub const MAX_SPACING: f64 = 3.0;

/// What the surroundings' relief says about the window's scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScaleEstimate {
    /// First lag, in mean edges, where the relief's autocorrelation falls through zero.
    pub zero_lag: Option<f64>,
    /// The autocorrelation's minimum between that lag and [`LOBE_REACH`] times it (`None` when
    /// the lags up to just past the knee already hold a crossing below it: the lobe is not
    /// read then).
    pub lobe: Option<f64>,
    /// RMS of the relief (O − S along the normal), in mean edges.
    pub relief_rms: f64,
    /// Signature sample spacing in mean edges (1 = the default).
    pub spacing: f64,
    /// Relief without a pattern scale: it is there (RMS at least [`MIN_RELIEF_EDGES`]), but
    /// its correlation reaches past the knee (or never crosses zero) without a pattern's deep
    /// lobe. All 33 scan holes measured are so (lags 5.1–13.9 or no crossing, lobes −0.05 to
    /// −0.18; README, Decisions "Coarse smoothing of broadband relief"), none of 88 synthetic
    /// cases is (lags 1.2–4.5 at the public scale; the coarser patterns past the knee have
    /// lobes of −0.30 to −0.66).
    pub broadband: bool,
}

/// Reads the spacing from the region's relief: `o` the input positions of the region, `s` the
/// coarse surface there (at the default window), `normals` S's vertex normals, `unit` the
/// region's mean edge length.
pub fn estimate_spacing(o: &[Vec3], s: &[Vec3], normals: &[Vec3], unit: f64) -> ScaleEstimate {
    let mut none = ScaleEstimate {
        zero_lag: None,
        lobe: None,
        relief_rms: 0.0,
        spacing: 1.0,
        broadband: false,
    };
    let n = o.len().min(s.len()).min(normals.len());
    if n < 2 || unit.is_nan() || unit <= 0.0 {
        return none;
    }
    let heights: Vec<f64> = (0..n).map(|v| (o[v] - s[v]).dot(&normals[v])).collect();
    let mean = heights.iter().sum::<f64>() / n as f64;
    let relief_rms = (heights.iter().map(|h| (h - mean).powi(2)).sum::<f64>() / n as f64).sqrt() / unit;
    none.relief_rms = relief_rms;
    if relief_rms < MIN_RELIEF_EDGES {
        return none;
    }
    let correlation = |max_lag: f64| {
        let bins = (max_lag / BIN_EDGES) as usize;
        radial_autocorrelation(&o[..n], &heights, n.div_ceil(SAMPLES), BIN_EDGES * unit, bins)
    };
    // A crossing before the knee keeps the default whatever follows it, and the lags up to
    // just past the knee cost ((knee + 1) / max lag)² ≈ 1/16 of the whole: read those first.
    let Some(near) = correlation(KNEE_EDGES + 1.0) else {
        return none;
    };
    if let Some((_, zero_lag)) = zero_crossing(&near)
        && zero_lag <= KNEE_EDGES
    {
        return ScaleEstimate {
            zero_lag: Some(zero_lag),
            ..none
        };
    }
    let Some(c) = correlation(MAX_LAG_EDGES) else {
        return none;
    };
    let bins = c.len();
    let Some((k, zero_lag)) = zero_crossing(&c) else {
        // correlated beyond every lag read: a shape, not a pattern
        return ScaleEstimate { broadband: true, ..none };
    };
    let end = ((LOBE_REACH * zero_lag / BIN_EDGES) as usize).min(bins);
    let lobe = c[k..end.max(k + 1)].iter().flatten().copied().fold(f64::INFINITY, f64::min);
    let lobe = lobe.is_finite().then_some(lobe);
    let spacing = if lobe.is_some_and(|l| l <= LOBE_MAX) {
        (1.0 + SLOPE_PER_EDGE * (zero_lag - KNEE_EDGES).max(0.0)).min(MAX_SPACING)
    } else {
        1.0
    };
    ScaleEstimate {
        zero_lag: Some(zero_lag),
        lobe,
        relief_rms,
        spacing,
        broadband: !lobe.is_some_and(|l| l <= LOBE_MAX),
    }
}

/// The lag (in mean edges) where the correlation `c` (bins of [`BIN_EDGES`]) first falls
/// through zero, with the bin that confirmed it: interpolated between the last bin at or above
/// zero and the first one below it. A bin that only grazes zero (above −[`CROSSING_EPS`], as
/// exact zeros of a grid-aligned pattern do in rounding) and is followed by positive ones is
/// no crossing.
fn zero_crossing(c: &[Option<f64>]) -> Option<(usize, f64)> {
    let lag = |b: usize| (b as f64 + 0.5) * BIN_EDGES;
    let mut last_nonneg: Option<(usize, f64)> = None;
    let mut first_neg: Option<(usize, f64)> = None;
    for (b, cb) in c.iter().enumerate() {
        let Some(x) = *cb else { continue };
        if x >= 0.0 {
            last_nonneg = Some((b, x));
            first_neg = None;
            continue;
        }
        let (nb, nx) = *first_neg.get_or_insert((b, x));
        if x < -CROSSING_EPS {
            return last_nonneg.map(|(pb, px)| (b, lag(pb) + (lag(nb) - lag(pb)) * px / (px - nx)));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit-spaced grid over a plane with relief `h(x, y)`; S is the flat plane.
    fn plane(h: impl Fn(f64, f64) -> f64) -> (Vec<Vec3>, Vec<Vec3>, Vec<Vec3>) {
        let mut o = Vec::new();
        for j in 0..120 {
            for i in 0..120 {
                let (x, y) = (i as f64, j as f64);
                o.push(Vec3::new(x, y, h(x, y)));
            }
        }
        let s = o.iter().map(|p| Vec3::new(p.x, p.y, 0.0)).collect();
        let n = vec![Vec3::z(); o.len()];
        (o, s, n)
    }

    /// An egg-crate turned 20° off the grid (aligned with it, its zeros fall exactly on
    /// lattice points).
    fn egg_crate(period: f64) -> impl Fn(f64, f64) -> f64 {
        move |x, y| {
            let k = 2.0 * std::f64::consts::PI / period;
            let (c, s) = (20f64.to_radians().cos(), 20f64.to_radians().sin());
            (k * (c * x + s * y)).sin() * (k * (c * y - s * x)).sin()
        }
    }

    #[test]
    fn the_crossing_is_interpolated_and_a_graze_is_not_one() {
        let lag = |b: usize| (b as f64 + 0.5) * BIN_EDGES;
        // 1.0, 0.5, −0.5: the zero lies halfway between bins 1 and 2.
        let (k, z) = zero_crossing(&[Some(1.0), Some(0.5), Some(-0.5)]).unwrap();
        assert_eq!(k, 2);
        assert!((z - 0.5 * (lag(1) + lag(2))).abs() < 1e-12, "{z}");
        // A bin that grazes zero and recovers is no crossing; the later one is.
        let c = [Some(1.0), Some(-0.01), Some(0.3), Some(0.2), Some(-0.2)];
        let (k, z) = zero_crossing(&c).unwrap();
        assert_eq!(k, 4);
        assert!((z - 0.5 * (lag(3) + lag(4))).abs() < 1e-12, "{z}");
        // A graze followed by a deep bin: the crossing lies before the graze's bin.
        let (k, z) = zero_crossing(&[Some(1.0), Some(-0.01), Some(-0.5)]).unwrap();
        assert_eq!(k, 2);
        assert!(z > lag(0) && z < lag(1), "{z}");
        // Unreached bins are skipped; a series that never falls below −ε has no crossing,
        // nor has one that starts below zero (nothing to interpolate from).
        let (_, z) = zero_crossing(&[Some(1.0), None, None, Some(-1.0)]).unwrap();
        assert!((z - 0.5 * (lag(0) + lag(3))).abs() < 1e-12, "{z}");
        assert_eq!(zero_crossing(&[Some(1.0), Some(-0.01), Some(0.5)]), None);
        assert_eq!(zero_crossing(&[Some(-0.5), Some(-0.6)]), None);
    }

    #[test]
    fn a_pattern_of_one_window_keeps_the_default_spacing() {
        let (o, s, n) = plane(egg_crate(12.0));
        let e = estimate_spacing(&o, &s, &n, 1.0);
        assert_eq!(e.spacing, 1.0, "{e:?}");
        assert!(e.zero_lag.unwrap() < KNEE_EDGES, "{e:?}");
        assert!(!e.broadband, "a pattern is not broadband: {e:?}");
    }

    #[test]
    fn a_coarser_pattern_spreads_the_samples_with_its_period() {
        let (o, s, n) = plane(egg_crate(24.0));
        let e24 = estimate_spacing(&o, &s, &n, 1.0);
        let (o, s, n) = plane(egg_crate(32.0));
        let e32 = estimate_spacing(&o, &s, &n, 1.0);
        assert!(e24.spacing > 1.4, "{e24:?}");
        assert!(e32.spacing > e24.spacing, "{e24:?} {e32:?}");
        assert!(!e24.broadband && !e32.broadband, "{e24:?} {e32:?}");
        // The lag is read in mean edges: a 12-unit period on a mesh of half-unit edges reads
        // as the 24-edge period.
        let (o, s, n) = plane(egg_crate(12.0));
        let e_fine = estimate_spacing(&o, &s, &n, 0.5);
        assert!((e_fine.spacing - e24.spacing).abs() < 0.2, "{e_fine:?} {e24:?}");
    }

    #[test]
    fn relief_without_a_period_keeps_the_default_spacing() {
        // A broad bump: correlated over long lags, no negative lobe worth the name.
        let (o, s, n) = plane(|x, y| (-((x - 60.0).powi(2) + (y - 60.0).powi(2)) / 800.0).exp());
        let e = estimate_spacing(&o, &s, &n, 1.0);
        assert_eq!(e.spacing, 1.0, "{e:?}");
        assert!(e.broadband, "{e:?}");
        // A 24-edge pattern a thousandth of an edge high is below the relief worth reading.
        let (o, s, n) = plane(|x, y| 1e-3 * egg_crate(24.0)(x, y));
        let e = estimate_spacing(&o, &s, &n, 1.0);
        assert!(e.relief_rms < MIN_RELIEF_EDGES, "{e:?}");
        assert_eq!(e.spacing, 1.0, "{e:?}");
        assert!(!e.broadband, "too faint to read: {e:?}");
        // A flat region has no relief at all.
        let (o, s, n) = plane(|_, _| 0.0);
        let e = estimate_spacing(&o, &s, &n, 1.0);
        assert_eq!(e.spacing, 1.0);
        assert!(!e.broadband, "{e:?}");
    }

    #[test]
    fn scattered_bumps_of_many_sizes_are_broadband() {
        // What a scan's surroundings look like against S: bumps and dents of 6–16 edges at
        // irregular places, no common period.
        let (o, s, n) = plane(crate::mesh::generate::scattered_bumps(12345, 60, 120.0, 6.0, 16.0));
        let e = estimate_spacing(&o, &s, &n, 1.0);
        assert_eq!(e.spacing, 1.0, "{e:?}");
        assert!(e.broadband, "{e:?}");
    }
}
