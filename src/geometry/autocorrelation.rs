//! Radial autocorrelation of a scalar field sampled on surface points: how alike the values at
//! two points are as a function of the distance between them. A periodic relief shows as a
//! correlation that falls through zero at a lag proportional to the period (0.38 periods for
//! a plane wave, whose radial mean is J0) and swings negative after it;
//! a shape or a scan's broadband relief decays with no deep negative lobe.

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

use crate::mesh::Vec3;

/// The correlation of `values` between points `lag` apart, in bins of `bin` width from 0 to
/// `bins · bin`: `c[b] = mean(f_i·f_j) / var(f)` over the pairs (i, j) whose distance falls in
/// bin b, f the values minus their mean, i one of every `stride`-th point (the sample set; its
/// partners are all points). `None` in the bins no pair reaches; `None` overall when the values
/// have no spread. Deterministic: each sample's sums are kept apart and added in sample order.
pub fn radial_autocorrelation(points: &[Vec3], values: &[f64], stride: usize, bin: f64, bins: usize) -> Option<Vec<Option<f64>>> {
    let n = points.len().min(values.len());
    if n < 2 || bin.is_nan() || bin <= 0.0 || bins == 0 {
        return None;
    }
    let mean = values[..n].iter().sum::<f64>() / n as f64;
    let centred: Vec<f64> = values[..n].iter().map(|v| v - mean).collect();
    let var = centred.iter().map(|f| f * f).sum::<f64>() / n as f64;
    if !(var.is_finite() && var > 0.0) {
        return None;
    }
    let coords: Vec<[f64; 3]> = points[..n].iter().map(|p| [p.x, p.y, p.z]).collect();
    let tree: ImmutableKdTree<f64, 3> = ImmutableKdTree::new_from_slice(&coords).ok()?;
    let reach = bin * bins as f64;
    let samples: Vec<usize> = (0..n).step_by(stride.max(1)).collect();
    let per_sample: Vec<Vec<(f64, u64)>> = samples
        .par_iter()
        .map(|&i| {
            let mut acc = vec![(0.0f64, 0u64); bins];
            let hits = tree
                .query(&coords[i])
                .within::<SquaredEuclidean<f64>>(reach * reach)
                .unsorted()
                .execute();
            // Sum in index order: the tree's visiting order must not decide the rounding.
            let mut partners: Vec<(u32, f64)> = hits.iter().map(|h| (h.item, h.distance)).collect();
            partners.sort_unstable_by_key(|&(j, _)| j);
            for (j, d2) in partners {
                let b = (d2.sqrt() / bin) as usize;
                if b < bins {
                    acc[b].0 += centred[i] * centred[j as usize];
                    acc[b].1 += 1;
                }
            }
            acc
        })
        .collect();
    let mut total = vec![(0.0f64, 0u64); bins];
    for acc in &per_sample {
        for (t, a) in total.iter_mut().zip(acc) {
            t.0 += a.0;
            t.1 += a.1;
        }
    }
    Some(total.iter().map(|&(s, c)| (c > 0).then(|| s / c as f64 / var)).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Points of a square grid of unit spacing with `h = cos(2π x / period)`.
    fn waves(period: f64) -> (Vec<Vec3>, Vec<f64>) {
        let mut p = Vec::new();
        let mut h = Vec::new();
        for j in 0..80 {
            for i in 0..80 {
                let (x, y) = (i as f64, j as f64);
                p.push(Vec3::new(x, y, 0.0));
                h.push((2.0 * std::f64::consts::PI * x / period).cos());
            }
        }
        (p, h)
    }

    #[test]
    fn a_cosine_decorrelates_and_swings_negative_where_j0_does() {
        let (p, h) = waves(16.0);
        let c = radial_autocorrelation(&p, &h, 7, 0.5, 40).unwrap();
        let at = |lag: f64| c[(lag / 0.5) as usize].unwrap();
        assert!(at(0.0) > 0.95, "zero lag {}", at(0.0));
        // In 2-D the radial mean of cos(2π r cosθ / P) is J0(2π r / P): its first zero is at
        // 0.38 P (6.1 here), its first minimum (−0.40) at 0.61 P (9.75).
        let first_negative = (0..40).find(|&b| c[b].is_some_and(|x| x < 0.0)).unwrap() as f64 * 0.5;
        assert!((5.0..=7.0).contains(&first_negative), "first negative bin at {first_negative}");
        assert!(at(9.75) < -0.3, "lobe {}", at(9.75));
    }

    #[test]
    fn a_constant_field_has_no_autocorrelation() {
        let (p, _) = waves(16.0);
        let h = vec![2.0; p.len()];
        assert!(radial_autocorrelation(&p, &h, 7, 0.5, 40).is_none());
    }
}
