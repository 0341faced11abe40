//! Initial triangulation of a hole loop (DESIGN §2.4 step 1, Liepa 2003).
//!
//! Dynamic programming over sub-polygons `(i, k)` minimizing, lexicographically, the largest
//! dihedral angle (measured as `1 − cos`, monotone in the angle) and then the total area:
//! O(b³) time, O(b²) memory. Loops longer than [`TriangulateParams::max_dp_vertices`] are first
//! split along short chords that cross the hole (with vertices inserted along the chord at
//! the loop's edge length) until every piece is small enough, so a loop of thousands of edges
//! fills in milliseconds instead of the minutes a full cubic search would take.

use std::collections::HashSet;

use crate::mesh::Vec3;

/// Tuning of the triangulation.
#[derive(Clone, Debug)]
pub struct TriangulateParams {
    /// Largest loop solved by the cubic dynamic program directly (default 256).
    pub max_dp_vertices: usize,
    /// Place the points inserted on a splitting chord between two loop vertices on the cubic
    /// Hermite curve whose end tangents lie in the surface's tangent planes (default true),
    /// instead of on the straight segment. A straight chord across a curved hole cuts under
    /// the surface, and the patch's cotangent weights, which the fairing takes from it, carry
    /// that into the fill (see `RefineParams::delaunay_input`). On a plane the curve is the
    /// segment.
    pub curved_chords: bool,
}

impl Default for TriangulateParams {
    fn default() -> Self {
        TriangulateParams {
            max_dp_vertices: 256,
            curved_chords: true,
        }
    }
}

/// The point at `t ∈ [0, 1]` of the cubic Hermite curve from `pa` to `pb` whose end tangents
/// are the chord projected into the tangent planes of the unit normals `na` and `nb`. For a
/// chord of a circle (normals along the radii) its midpoint rises by `½·R·sin²α·cos α`, α the
/// half-angle, against the arc's `R·(1 − cos α)`: both `R·α²/2` to second order.
fn hermite_chord_point(pa: Vec3, pb: Vec3, na: Vec3, nb: Vec3, t: f64) -> Vec3 {
    let d = pb - pa;
    let ta = d - na * d.dot(&na);
    let tb = d - nb * d.dot(&nb);
    let (t2, t3) = (t * t, t * t * t);
    pa * (2.0 * t3 - 3.0 * t2 + 1.0) + ta * (t3 - 2.0 * t2 + t) + pb * (-2.0 * t3 + 3.0 * t2) + tb * (t3 - t2)
}

/// A triangulated hole. Vertex indices `< n` are the loop's (in loop order), indices `≥ n`
/// are `extra_points[i − n]`, inserted on splitting chords or at the centre of a fan.
#[derive(Clone, Debug, Default)]
pub struct Triangulation {
    pub extra_points: Vec<Vec3>,
    /// Oriented consistently with the surrounding surface.
    pub triangles: Vec<[u32; 3]>,
    /// Chords used to split a long loop.
    pub splits: usize,
    /// Pieces that only a fan from an inserted centre could triangulate without a bridge or an
    /// edge an earlier piece holds.
    pub fans: usize,
    /// Of those, fans with a triangle turned against the piece (a centre that does not see
    /// every edge of a far-from-convex piece).
    pub folded_fans: usize,
}

/// Triangulates the loop `points` (surface on the left of the walk `points[i] → points[i+1]`).
/// `edge_normals[i]` is the normal of the original face on edge `i → i+1` (its dihedral angle
/// with the fill counts, for a smooth seam); `vertex_normals[i]` the surface normal at
/// `points[i]`, used to keep splitting chords inside the hole.
///
/// `forbidden` lists pairs of loop indices `(i, j)`, `i < j`, already joined by an edge of the
/// surrounding surface (a "bridge" across a narrow hole): using them as a diagonal would make
/// that edge non-manifold, so no triangle or chord may use them.
pub fn triangulate_hole(
    points: &[Vec3],
    edge_normals: &[Vec3],
    vertex_normals: &[Vec3],
    forbidden: &HashSet<(u32, u32)>,
    params: &TriangulateParams,
    canceled: &dyn Fn() -> bool,
) -> Option<Triangulation> {
    let n = points.len();
    let mut all: Vec<Vec3> = points.to_vec();
    let mut out = Triangulation::default();
    if n < 3 {
        return Some(out);
    }
    let mean_edge = (0..n).map(|i| (points[(i + 1) % n] - points[i]).norm()).sum::<f64>() / n as f64;
    // Work list of sub-loops: (vertex ids, per-edge outside normal if the edge is original).
    let first: Vec<u32> = (0..n as u32).collect();
    let first_normals: Vec<Option<Vec3>> = edge_normals.iter().map(|&v| Some(v)).collect();
    let mut work = vec![(first, first_normals)];
    // A chord bounds both of its pieces, so a diagonal between two of its points can be
    // triangulated in both: one edge with four faces. A piece may not use an edge that an
    // earlier piece already holds (a piece's own boundary edges are no diagonals of it).
    let mut used: HashSet<(u32, u32)> = HashSet::new();
    while let Some((ids, normals)) = work.pop() {
        if canceled() {
            return None;
        }
        let own;
        let piece_forbidden = if used.is_empty() {
            forbidden
        } else {
            let members: HashSet<u32> = ids.iter().copied().collect();
            let mut f = forbidden.clone();
            f.extend(used.iter().filter(|&&(a, b)| members.contains(&a) && members.contains(&b)));
            own = f;
            &own
        };
        let chord = if ids.len() <= params.max_dp_vertices.max(3) {
            None
        } else {
            // no chord both crosses the hole and shrinks the loop (e.g. a zero-width crack):
            // the piece is solved directly; so is one whose chord, with no point inserted on
            // it, would be an edge an earlier piece holds
            split_chord(&all, &ids, |v| vertex_normals.get(v as usize).copied(), forbidden, mean_edge)
                .filter(|&(a, b, inserted)| inserted > 0 || !is_forbidden(piece_forbidden, ids[a], ids[b]))
        };
        let Some((a, b, inserted)) = chord else {
            let first = out.triangles.len();
            if !liepa_dp(&all, &ids, &normals, piece_forbidden, &mut out.triangles) {
                // Every triangulation of the piece's own vertices uses a bridge or an edge an
                // earlier piece holds (both diagonals of a quad are surface edges, around a
                // handle): a fan from a point inserted at the mean of its vertices needs no
                // diagonal at all. In a piece that is far from convex that point may not see
                // every edge; such a fan folds, and is counted.
                out.triangles.truncate(first);
                let c = ids.iter().map(|&v| all[v as usize]).sum::<Vec3>() / ids.len() as f64;
                all.push(c);
                let c = (all.len() - 1) as u32;
                let m = ids.len();
                out.triangles.extend((0..m).map(|i| [ids[(i + 1) % m], ids[i], c]));
                out.fans += 1;
                // Newell's normal of the piece, about the centre (absolute coordinates far from
                // the origin would cancel); the fan's triangles run against the loop.
                let centre = all[c as usize];
                let p = |i: usize| all[ids[i % m] as usize] - centre;
                let piece_normal: Vec3 = (0..m).map(|i| p(i).cross(&p(i + 1))).sum();
                let folds = out.triangles[first..].iter().any(|t| {
                    let [a, b, q] = t.map(|v| all[v as usize]);
                    (b - a).cross(&(q - a)).dot(&piece_normal) >= 0.0
                });
                if folds {
                    out.folded_fans += 1;
                }
            }
            for t in &out.triangles[first..] {
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    used.insert((a.min(b), a.max(b)));
                }
            }
            continue;
        };
        out.splits += 1;
        let (pa, pb) = (all[ids[a] as usize], all[ids[b] as usize]);
        // Inserted points have no normal: a chord from or to one stays straight.
        let normals_ab = match (vertex_normals.get(ids[a] as usize), vertex_normals.get(ids[b] as usize)) {
            (Some(&na), Some(&nb)) if params.curved_chords && na.norm() > 0.0 && nb.norm() > 0.0 => Some((na, nb)),
            _ => None,
        };
        let path: Vec<u32> = (1..=inserted)
            .map(|s| {
                let t = s as f64 / (inserted + 1) as f64;
                all.push(match normals_ab {
                    Some((na, nb)) => hermite_chord_point(pa, pb, na, nb, t),
                    None => pa + (pb - pa) * t,
                });
                (all.len() - 1) as u32
            })
            .collect();
        // Piece 1: a..=b along the loop, back along the chord b → a.
        let mut ids1: Vec<u32> = ids[a..=b].to_vec();
        let mut nrm1: Vec<Option<Vec3>> = normals[a..b].to_vec();
        nrm1.push(None);
        for &p in path.iter().rev() {
            ids1.push(p);
            nrm1.push(None);
        }
        // Piece 2: b..=a wrapping, forward along the chord a → b.
        let m = ids.len();
        let mut ids2: Vec<u32> = (b..a + m + 1).map(|i| ids[i % m]).collect();
        let mut nrm2: Vec<Option<Vec3>> = (b..a + m).map(|i| normals[i % m]).collect();
        nrm2.push(None);
        for &p in &path {
            ids2.push(p);
            nrm2.push(None);
        }
        work.push((ids2, nrm2));
        work.push((ids1, nrm1));
    }
    out.extra_points = all.split_off(n);
    Some(out)
}

/// Picks a chord `(a, b)`, `a < b`, of the sub-loop `ids` for splitting: both pieces get at
/// least a quarter of the vertices, the chord leaves both ends towards the hole side (so it
/// does not cut across surface that is not missing), and among those the chord is shortest
/// relative to the loop arc it cuts off.
/// Returns `(a, b, points to insert on the chord)`, or `None` when no chord crosses the hole
/// while making both pieces shorter than the loop.
fn split_chord(
    all: &[Vec3],
    ids: &[u32],
    vertex_normal: impl Fn(u32) -> Option<Vec3>,
    forbidden: &HashSet<(u32, u32)>,
    mean_edge: f64,
) -> Option<(usize, usize, usize)> {
    let m = ids.len();
    let p = |i: usize| all[ids[i % m] as usize];
    let mut arc = vec![0.0; m + 1];
    for i in 0..m {
        arc[i + 1] = arc[i] + (p(i + 1) - p(i)).norm();
    }
    let total = arc[m];
    // Direction into the hole at each vertex: the surface lies left of the walk, so the hole is
    // to the right, along t × n. Vertices inserted on chords have no normal: any direction.
    let inward: Vec<Option<Vec3>> = (0..m)
        .map(|i| {
            let n = vertex_normal(ids[i])?;
            let t = p(i + 1) - p(i + m - 1);
            let d = t.cross(&n);
            (d.norm() > 0.0).then(|| d.normalize())
        })
        .collect();
    let min_gap = (m / 4).max(2);
    let mut best: Option<(bool, f64, usize, usize, usize)> = None;
    for a in 0..m {
        for b in a + min_gap..m {
            if m - (b - a) < min_gap {
                break;
            }
            let chord = p(b) - p(a);
            let d = chord.norm();
            let cut = (arc[b] - arc[a]).min(total - (arc[b] - arc[a]));
            let ratio = d / cut.max(f64::MIN_POSITIVE);
            if is_forbidden(forbidden, ids[a], ids[b]) {
                continue;
            }
            // Both pieces must shrink, or splitting never ends (a chord along a crack).
            let steps = d / mean_edge;
            if !steps.is_finite() {
                continue;
            }
            let inserted = (steps.round() as usize).saturating_sub(1);
            if (b - a) + 1 + inserted >= m || (m - (b - a)) + 1 + inserted >= m {
                continue;
            }
            // Vertices inserted on earlier chords have no normal: any direction is fine there.
            // A loop vertex whose tangent vanishes (the tip of a crack) gives no direction and
            // accepts none.
            let toward = |i: usize, sign: f64| match (&inward[i], vertex_normal(ids[i]).is_some()) {
                (Some(w), _) => sign * w.dot(&chord) > 0.0,
                (None, has_normal) => !has_normal,
            };
            let inside = toward(a, 1.0) && toward(b, -1.0);
            let better = match best {
                None => true,
                Some((bi, br, _, _, _)) => (inside && !bi) || (inside == bi && ratio < br),
            };
            if better {
                best = Some((inside, ratio, a, b, inserted));
            }
        }
    }
    best.map(|(_, _, a, b, inserted)| (a, b, inserted))
}

#[derive(Clone, Copy)]
struct Cost {
    angle: f64,
    area: f64,
}

impl Cost {
    fn better_than(self, o: Cost) -> bool {
        self.angle < o.angle || (self.angle == o.angle && self.area < o.area)
    }
}

/// Dihedral measure `1 − cos θ` between unit normals (0 flat, 2 folded back).
#[inline]
fn bend(a: &Vec3, b: &Vec3) -> f64 {
    1.0 - a.dot(b)
}

fn is_forbidden(forbidden: &HashSet<(u32, u32)>, a: u32, b: u32) -> bool {
    !forbidden.is_empty() && forbidden.contains(&(a.min(b), a.max(b)))
}

/// Liepa's dynamic program on the polygon `ids` (sub-loop of `all`), appending triangles.
fn liepa_dp(all: &[Vec3], ids: &[u32], normals: &[Option<Vec3>], forbidden: &HashSet<(u32, u32)>, tris: &mut Vec<[u32; 3]>) -> bool {
    let n = ids.len();
    if n == 3 {
        tris.push([ids[2], ids[1], ids[0]]);
        return true;
    }
    let p = |i: usize| all[ids[i] as usize];
    let idx = |i: usize, k: usize| i * n + k;
    let mut cost = vec![Cost { angle: 0.0, area: 0.0 }; n * n];
    let mut choice = vec![u32::MAX; n * n];
    let mut tri_normal = vec![Vec3::zeros(); n * n];
    // Normal of the fill triangle over (i, m, k), oriented (k, m, i) to match the surface.
    let unit_normal = |i: usize, m: usize, k: usize| -> Option<Vec3> {
        let nn = (p(m) - p(k)).cross(&(p(i) - p(k)));
        let len = nn.norm();
        (len > 1e-300).then(|| nn / len)
    };
    for gap in 2..n {
        for i in 0..n - gap {
            let k = i + gap;
            if !(i == 0 && k == n - 1) && is_forbidden(forbidden, ids[i], ids[k]) {
                // no triangulation may use this diagonal
                cost[idx(i, k)] = Cost {
                    angle: f64::INFINITY,
                    area: f64::INFINITY,
                };
                choice[idx(i, k)] = (i + 1) as u32;
                continue;
            }
            let mut best = Cost {
                angle: f64::INFINITY,
                area: f64::INFINITY,
            };
            let mut best_m = u32::MAX;
            let mut best_n = Vec3::zeros();
            for m in i + 1..k {
                let nt = unit_normal(i, m, k);
                let area = 0.5 * (p(m) - p(i)).cross(&(p(k) - p(i))).norm();
                let mut angle = cost[idx(i, m)].angle.max(cost[idx(m, k)].angle);
                match nt {
                    None => angle = angle.max(2.0),
                    Some(nt) => {
                        let side = |a: usize, b: usize| -> f64 {
                            if b == a + 1 {
                                normals[a].map_or(0.0, |o| bend(&nt, &o))
                            } else {
                                bend(&nt, &tri_normal[idx(a, b)])
                            }
                        };
                        angle = angle.max(side(i, m)).max(side(m, k));
                        if i == 0 && k == n - 1 {
                            // the closing edge (n−1 → 0) of the whole sub-loop
                            angle = angle.max(normals[n - 1].map_or(0.0, |o| bend(&nt, &o)));
                        }
                    }
                }
                let c = Cost {
                    angle,
                    area: area + cost[idx(i, m)].area + cost[idx(m, k)].area,
                };
                if c.better_than(best) || best_m == u32::MAX {
                    best = c;
                    best_m = m as u32;
                    best_n = nt.unwrap_or_else(Vec3::zeros);
                }
            }
            cost[idx(i, k)] = best;
            choice[idx(i, k)] = best_m;
            tri_normal[idx(i, k)] = best_n;
        }
    }
    // A forbidden diagonal costs ∞, which a triangulation without one never reaches (a
    // degenerate triangle costs 2).
    if cost[idx(0, n - 1)].angle == f64::INFINITY {
        return false;
    }
    // Unwind the choices.
    let mut stack = vec![(0usize, n - 1)];
    while let Some((i, k)) = stack.pop() {
        if k < i + 2 {
            continue;
        }
        let m = choice[idx(i, k)] as usize;
        tris.push([ids[k], ids[m], ids[i]]);
        stack.push((i, m));
        stack.push((m, k));
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn diagonal(tris: &[[u32; 3]]) -> (u32, u32) {
        // the one edge of a two-triangle quad that both triangles share
        let edges = |t: &[u32; 3]| {
            [
                (t[0].min(t[1]), t[0].max(t[1])),
                (t[1].min(t[2]), t[1].max(t[2])),
                (t[2].min(t[0]), t[2].max(t[0])),
            ]
        };
        let a = edges(&tris[0]);
        let b = edges(&tris[1]);
        *a.iter().find(|e| b.contains(e)).expect("two triangles share the diagonal")
    }

    #[test]
    fn hermite_chord_is_straight_on_a_plane_and_follows_a_circle() {
        let (pa, pb, up) = (Vec3::new(0.0, 0.0, 0.0), Vec3::new(3.0, 1.0, 0.0), Vec3::z());
        for t in [0.0, 0.25, 0.5, 1.0] {
            assert!((hermite_chord_point(pa, pb, up, up, t) - (pa + (pb - pa) * t)).norm() < 1e-12);
        }
        // a chord of half-angle α on a circle of radius r around the origin, normals radial
        let (r, alpha) = (10.0f64, 0.3f64);
        let pa = Vec3::new(-r * alpha.sin(), 0.0, r * alpha.cos());
        let pb = Vec3::new(r * alpha.sin(), 0.0, r * alpha.cos());
        let mid = hermite_chord_point(pa, pb, pa / r, pb / r, 0.5);
        let lift = mid.z - r * alpha.cos();
        assert!((lift - 0.5 * r * alpha.sin().powi(2) * alpha.cos()).abs() < 1e-12, "lift {lift}");
        // within 7 % of the arc's sagitta (0.447) at α = 0.3, where the straight chord has 0
        let sagitta = r * (1.0 - alpha.cos());
        assert!((lift - sagitta).abs() < 0.1 * sagitta, "lift {lift} vs sagitta {sagitta}");
        assert!((hermite_chord_point(pa, pb, pa / r, pb / r, 1.0) - pb).norm() < 1e-12);
    }

    /// Loops on a sphere (normals radial, so split chords bow outward like the surface), with a
    /// wavy rim and a small DP limit: many chords, each with inserted points.
    #[test]
    fn split_loops_triangulate_to_a_manifold_disk() {
        let params = TriangulateParams {
            max_dp_vertices: 24,
            ..TriangulateParams::default()
        };
        for (n, waves, depth) in [(150usize, 5.0f64, 0.25f64), (240, 7.0, 0.3), (199, 3.0, 0.4), (301, 11.0, 0.15)] {
            let r = 10.0;
            let pts: Vec<Vec3> = (0..n)
                .map(|i| {
                    let t = std::f64::consts::TAU * i as f64 / n as f64;
                    let a = 0.6 * (1.0 + depth * (waves * t).sin());
                    // surface on the left of the walk seen from outside: walk clockwise
                    Vec3::new(r * a.sin() * t.cos(), -r * a.sin() * t.sin(), r * a.cos())
                })
                .collect();
            let normals: Vec<Vec3> = pts.iter().map(|p| -p / r).collect();
            let tri = triangulate_hole(&pts, &normals, &normals, &HashSet::new(), &params, &|| false).unwrap();
            assert!(
                tri.splits > 0 && !tri.extra_points.is_empty(),
                "loop {n}: chords with inserted points"
            );
            let mut directed: HashMap<(u32, u32), usize> = HashMap::new();
            for t in &tri.triangles {
                assert!(t[0] != t[1] && t[1] != t[2] && t[2] != t[0], "loop {n}: degenerate triangle {t:?}");
                for k in 0..3 {
                    *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
                }
            }
            for (&(a, b), &c) in &directed {
                assert_eq!(c, 1, "loop {n}: edge ({a}, {b}) used {c} times in the same direction");
                let (i, j) = (a as usize, b as usize);
                // (checked for both indices on the loop first: chord points lie beyond n)
                let on_loop = i < n && j < n && {
                    let step = (j + n - i) % n;
                    step == 1 || step == n - 1
                };
                let inner = directed.contains_key(&(b, a));
                assert!(
                    on_loop != inner,
                    "loop {n}: edge ({a}, {b}) is neither a loop edge nor shared by two triangles"
                );
            }
            // a disk: V − E + F = 1
            let v = n + tri.extra_points.len();
            let e = directed.keys().filter(|&&(a, b)| a < b || !directed.contains_key(&(b, a))).count();
            assert_eq!(v as i64 - e as i64 + tri.triangles.len() as i64, 1, "loop {n}: not a disk");
        }
    }

    /// A flat quad (not a square: one diagonal is the better) and its normals.
    fn quad() -> ([Vec3; 4], [Vec3; 4]) {
        let pts = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.2, 1.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        (pts, [Vec3::z(); 4])
    }

    #[test]
    fn forbidden_diagonal_is_never_used() {
        let (pts, up) = quad();
        let free = triangulate_hole(&pts, &up, &up, &HashSet::new(), &TriangulateParams::default(), &|| false).unwrap();
        assert_eq!(free.triangles.len(), 2);
        let used = diagonal(&free.triangles);
        let forbidden: HashSet<(u32, u32)> = [used].into_iter().collect();
        let constrained = triangulate_hole(&pts, &up, &up, &forbidden, &TriangulateParams::default(), &|| false).unwrap();
        let other = diagonal(&constrained.triangles);
        assert_ne!(other, used);
        assert!(other == (0, 2) || other == (1, 3));
    }

    /// A quad both of whose diagonals are surface edges (a loop around a handle): no
    /// triangulation of its own vertices avoids them, a fan from the mean of its vertices does.
    #[test]
    fn a_quad_whose_diagonals_are_both_bridges_is_filled_around_its_centre() {
        let (pts, up) = quad();
        let forbidden: HashSet<(u32, u32)> = [(0, 2), (1, 3)].into_iter().collect();
        let t = triangulate_hole(&pts, &up, &up, &forbidden, &TriangulateParams::default(), &|| false).unwrap();
        assert_eq!((t.fans, t.extra_points.len(), t.triangles.len()), (1, 1, 4));
        assert!((t.extra_points[0] - pts.iter().sum::<Vec3>() / 4.0).norm() < 1e-12);
        for tri in &t.triangles {
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                assert!(!forbidden.contains(&(a.min(b), a.max(b))), "bridge ({a}, {b}) used");
            }
        }
        // each loop edge once, against the loop's direction (the surface's side)
        for i in 0..4u32 {
            let (a, b) = (i, (i + 1) % 4);
            let uses = t
                .triangles
                .iter()
                .filter(|tr| (0..3).any(|k| tr[k] == b && tr[(k + 1) % 3] == a))
                .count();
            assert_eq!(uses, 1, "loop edge {a} → {b}");
        }
        assert_eq!(t.folded_fans, 0);
        // with one diagonal free, the dynamic program takes it and inserts nothing
        let one: HashSet<(u32, u32)> = [(0, 2)].into_iter().collect();
        let t = triangulate_hole(&pts, &up, &up, &one, &TriangulateParams::default(), &|| false).unwrap();
        assert_eq!((t.fans, t.extra_points.len(), diagonal(&t.triangles)), (0, 0, (1, 3)));
        // a dart: the mean of its vertices lies in its notch, outside it, and the fan folds
        let dart = [
            Vec3::new(0.0, 0.0, 0.0),
            Vec3::new(3.0, 1.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::new(2.5, 1.0, 0.0),
        ];
        let t = triangulate_hole(&dart, &up, &up, &forbidden, &TriangulateParams::default(), &|| false).unwrap();
        assert_eq!((t.fans, t.folded_fans), (1, 1));
    }
}
