//! Refinement of the initial hole triangulation to the surrounding density
//! (DESIGN §2.4 step 2, Liepa 2003 §3.2): split triangles at their centroid while they are
//! large relative to the interpolated local scale σ, then flip interior edges to keep the
//! triangulation Delaunay-like, until stable.
//!
//! The patch keeps its own compact half-edge arrays (opposites updated locally by each split
//! and flip) and a work stack of edges to re-check, so refinement is linear in the output size
//! rather than a hash map lookup per edge and full passes over all edges.

use std::collections::HashSet;

use crate::mesh::Vec3;

const NONE: u32 = u32::MAX;

/// Tuning of the refinement.
#[derive(Clone, Debug)]
pub struct RefineParams {
    /// Liepa's density factor α: a triangle is split while α·|c − vᵢ| exceeds the scale σ at
    /// its centroid and at each corner (default √2).
    pub density: f64,
    /// Upper bound on split rounds (guards pathological input; default 64).
    pub max_rounds: usize,
    /// Upper bound on the number of vertices of the patch (default 4 million).
    pub max_vertices: usize,
    /// Flip the input triangulation to Delaunay before refining (default false). Off, only the
    /// edges around each split are relaxed (Liepa; CGAL's refine does the same): on a curved
    /// hole the minimal-dihedral triangulation runs its long edges along the surface (a
    /// cylinder's generators), and planar-Delaunay flips replace them by edges across it that
    /// cut under the surface; the fairing's cotangent weights are taken on this patch, so the
    /// faired fill sinks with it. On, the whole input is flipped to locally Delaunay first
    /// (the relief mode's layout, see `SmoothFillParams::relief_patch`).
    pub delaunay_input: bool,
}

impl Default for RefineParams {
    fn default() -> Self {
        RefineParams {
            density: std::f64::consts::SQRT_2,
            max_rounds: 64,
            max_vertices: 4_000_000,
            delaunay_input: false,
        }
    }
}

/// A triangle patch being refined. Patch-boundary edges (the hole loop) are never flipped.
#[derive(Clone, Debug)]
pub struct Patch {
    pub positions: Vec<Vec3>,
    /// Local scale σ per vertex.
    pub sigma: Vec<f64>,
    pub triangles: Vec<[u32; 3]>,
    /// Vertex pairs `(a, b)`, `a < b`, that no flip may join: loop vertices already joined by
    /// an edge of the surrounding surface (a bridge), whose edge would get a third face.
    pub forbidden: HashSet<(u32, u32)>,
}

#[derive(Debug, thiserror::Error)]
pub enum RefineError {
    #[error("refinement canceled")]
    Canceled,
    #[error("{0}")]
    Patch(String),
}

/// Refines `patch` in place. Returns the number of split rounds run, or an error when the
/// triangles do not form an oriented manifold patch or `canceled` returned true (checked every
/// round and every 4,096 triangles).
pub fn refine_patch(patch: &mut Patch, params: &RefineParams, canceled: &dyn Fn() -> bool) -> Result<usize, RefineError> {
    let mut opp = build_opposites(&patch.triangles).map_err(RefineError::Patch)?;
    let mut stack: Vec<u32> = if params.delaunay_input {
        (0..opp.len() as u32).collect()
    } else {
        Vec::new()
    };
    flip_until_delaunay(patch, &mut opp, &mut stack);
    let mut rounds = 0;
    while rounds < params.max_rounds {
        rounds += 1;
        let mut split_any = false;
        let count = patch.triangles.len();
        for f in 0..count {
            if patch.positions.len() >= params.max_vertices {
                break;
            }
            if f % 4096 == 0 && canceled() {
                return Err(RefineError::Canceled);
            }
            let t = patch.triangles[f];
            let p = t.map(|v| patch.positions[v as usize]);
            let c = (p[0] + p[1] + p[2]) / 3.0;
            let sc = t.iter().map(|&v| patch.sigma[v as usize]).sum::<f64>() / 3.0;
            // A (near-)degenerate triangle (collinear corners, e.g. along a crack) is never
            // split: its centroid would make zero-area faces that no solve can place.
            let area2 = (p[1] - p[0]).cross(&(p[2] - p[0])).norm();
            let split = area2 > 1e-6 * sc * sc
                && (0..3).all(|i| {
                    let d = params.density * (c - p[i]).norm();
                    d > sc && d > patch.sigma[t[i] as usize]
                });
            if split {
                split_any = true;
                patch.positions.push(c);
                patch.sigma.push(sc);
                split_face(patch, &mut opp, f as u32, (patch.positions.len() - 1) as u32);
                // Liepa relaxes the three original edges right away.
                stack.extend_from_slice(&[
                    3 * f as u32,
                    3 * (patch.triangles.len() as u32 - 2),
                    3 * (patch.triangles.len() as u32 - 1),
                ]);
                flip_until_delaunay(patch, &mut opp, &mut stack);
            }
        }
        if !split_any {
            break;
        }
    }
    Ok(rounds)
}

fn build_opposites(tris: &[[u32; 3]]) -> Result<Vec<u32>, String> {
    let mut keyed: Vec<(u32, u32, u32)> = Vec::with_capacity(tris.len() * 3);
    for (f, t) in tris.iter().enumerate() {
        for i in 0..3 {
            keyed.push((t[i], t[(i + 1) % 3], (3 * f + i) as u32));
        }
    }
    keyed.sort_unstable();
    for w in keyed.windows(2) {
        if w[0].0 == w[1].0 && w[0].1 == w[1].1 {
            return Err(format!("patch edge ({}, {}) is used twice in the same direction", w[0].0, w[0].1));
        }
    }
    let mut opp = vec![NONE; tris.len() * 3];
    for &(a, b, h) in &keyed {
        if let Ok(k) = keyed.binary_search_by(|e| (e.0, e.1).cmp(&(b, a))) {
            opp[h as usize] = keyed[k].2;
        }
    }
    Ok(opp)
}

#[inline]
fn next(h: u32) -> u32 {
    if h % 3 == 2 { h - 2 } else { h + 1 }
}
#[inline]
fn prev(h: u32) -> u32 {
    if h.is_multiple_of(3) { h + 2 } else { h - 1 }
}
#[inline]
fn link(opp: &mut [u32], h: u32, g: u32) {
    opp[h as usize] = g;
    if g != NONE {
        opp[g as usize] = h;
    }
}

/// Splits face `f` at the new vertex `vc` into three faces (`f` and two appended ones).
fn split_face(patch: &mut Patch, opp: &mut Vec<u32>, f: u32, vc: u32) {
    let [a, b, c] = patch.triangles[f as usize];
    let (o1, o2) = (opp[3 * f as usize + 1], opp[3 * f as usize + 2]);
    let f1 = patch.triangles.len() as u32;
    let f2 = f1 + 1;
    patch.triangles[f as usize] = [a, b, vc];
    patch.triangles.push([b, c, vc]);
    patch.triangles.push([c, a, vc]);
    opp.extend_from_slice(&[NONE; 6]);
    link(opp, 3 * f1, o1);
    link(opp, 3 * f2, o2);
    link(opp, 3 * f + 1, 3 * f1 + 2);
    link(opp, 3 * f1 + 1, 3 * f2 + 2);
    link(opp, 3 * f2 + 1, 3 * f + 2);
}

fn angle_at(apex: Vec3, p: Vec3, q: Vec3) -> f64 {
    let (u, v) = (p - apex, q - apex);
    u.cross(&v).norm().atan2(u.dot(&v))
}

/// Whether vertex `d` is already a neighbour of the origin of half-edge `h_out` (walks the
/// fan around it in both directions).
fn is_neighbor(patch: &Patch, opp: &[u32], h_out: u32, d: u32) -> bool {
    let to = |h: u32| patch.triangles[(h / 3) as usize][((h % 3 + 1) % 3) as usize];
    let from = |h: u32| patch.triangles[(h / 3) as usize][(h % 3) as usize];
    // one direction: h → opp(prev(h))
    let mut h = h_out;
    loop {
        if to(h) == d || from(prev(h)) == d {
            return true;
        }
        let o = opp[prev(h) as usize];
        if o == NONE {
            break;
        }
        h = o;
        if h == h_out {
            return false;
        }
    }
    // other direction: h → next(opp(h))
    let mut h = h_out;
    loop {
        let o = opp[h as usize];
        if o == NONE {
            return false;
        }
        h = next(o);
        if h == h_out {
            return false;
        }
        if to(h) == d || from(prev(h)) == d {
            return true;
        }
    }
}

/// Flips the edges on the stack (and the edges next to each flip) until every checked interior
/// edge is locally Delaunay: the two angles opposite it sum to at most π. A flip that would
/// fold the pair or duplicate an edge is skipped.
fn flip_until_delaunay(patch: &mut Patch, opp: &mut [u32], stack: &mut Vec<u32>) {
    let mut budget = 64 * patch.triangles.len() + 1024;
    while let Some(h) = stack.pop() {
        let g = opp[h as usize];
        if g == NONE || budget == 0 {
            continue;
        }
        budget -= 1;
        let (f, gf) = (h / 3, g / 3);
        let tf = patch.triangles[f as usize];
        let tg = patch.triangles[gf as usize];
        let a = tf[(h % 3) as usize];
        let b = tf[((h % 3 + 1) % 3) as usize];
        let c = tf[((h % 3 + 2) % 3) as usize];
        let d = tg[((g % 3 + 2) % 3) as usize];
        let pos = |v: u32| patch.positions[v as usize];
        let (pa, pb, pc, pd) = (pos(a), pos(b), pos(c), pos(d));
        if c == d || angle_at(pc, pa, pb) + angle_at(pd, pa, pb) <= std::f64::consts::PI + 1e-12 {
            continue;
        }
        let n_old = (pb - pa).cross(&(pc - pa)) + (pa - pb).cross(&(pd - pb));
        let n1 = (pd - pa).cross(&(pc - pa));
        let n2 = (pb - pd).cross(&(pc - pd));
        if n1.dot(&n_old) <= 0.0 || n2.dot(&n_old) <= 0.0 {
            continue;
        }
        if is_neighbor(patch, opp, prev(h), d) || patch.forbidden.contains(&(c.min(d), c.max(d))) {
            continue;
        }
        let (o_bc, o_ca) = (opp[next(h) as usize], opp[prev(h) as usize]);
        let (o_ad, o_db) = (opp[next(g) as usize], opp[prev(g) as usize]);
        patch.triangles[f as usize] = [a, d, c];
        patch.triangles[gf as usize] = [d, b, c];
        link(opp, 3 * f, o_ad);
        link(opp, 3 * f + 1, 3 * gf + 2);
        link(opp, 3 * f + 2, o_ca);
        link(opp, 3 * gf, o_db);
        link(opp, 3 * gf + 1, o_bc);
        stack.extend_from_slice(&[3 * f, 3 * f + 2, 3 * gf, 3 * gf + 1]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn has_edge(tris: &[[u32; 3]], a: u32, b: u32) -> bool {
        tris.iter()
            .any(|t| (0..3).any(|k| (t[k], t[(k + 1) % 3]) == (a, b) || (t[k], t[(k + 1) % 3]) == (b, a)))
    }

    /// A long thin quad cut along its long diagonal: the Delaunay flip takes the short one,
    /// unless that pair is a bridge (an edge of the surface outside the patch).
    #[test]
    fn no_flip_joins_a_forbidden_pair() {
        let positions = vec![
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(5.0, -0.5, 0.0),
            Vec3::new(10.0, 0.0, 0.0),
            Vec3::new(5.0, 0.5, 0.0),
        ];
        let params = RefineParams {
            delaunay_input: true,
            max_rounds: 0,
            ..RefineParams::default()
        };
        let make = |forbidden: HashSet<(u32, u32)>| Patch {
            positions: positions.clone(),
            sigma: vec![100.0; 4],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            forbidden,
        };
        let mut free = make(HashSet::new());
        refine_patch(&mut free, &params, &|| false).unwrap();
        assert!(has_edge(&free.triangles, 1, 3) && !has_edge(&free.triangles, 0, 2));
        let mut kept = make([(1, 3)].into_iter().collect());
        refine_patch(&mut kept, &params, &|| false).unwrap();
        assert!(has_edge(&kept.triangles, 0, 2) && !has_edge(&kept.triangles, 1, 3));
    }
}
