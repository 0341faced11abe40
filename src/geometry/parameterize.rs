//! Mean-value parameterization of a disk onto the unit square (DESIGN §2.6).
//!
//! The outer loop goes to the square's boundary by arc length with four corners at about
//! quarter arc lengths; every other vertex is a convex combination of its neighbours with
//! Floater's mean-value weights `ωᵢⱼ = (tan(αᵢⱼ/2) + tan(βᵢⱼ/2)) / rᵢⱼ` (`αᵢⱼ, βᵢⱼ` the angles
//! at `i` on either side of edge `ij`, `rᵢⱼ = |vᵢ − vⱼ|`). The weights are positive, so by
//! Tutte/Floater the map is a bijection onto the (convex) square for a disk: no flipped
//! triangle. The non-symmetric system is solved by one sparse LU solve (u and v together), or,
//! past [`ITERATIVE_MIN_UNKNOWNS`] interior vertices with faer running sequentially (as the
//! CLI and the service set it), by GMRES preconditioned with the
//! Cholesky factor of its symmetrized weights (about 22 steps to a residual of 1e-14; the LU
//! again if that does not converge): faer's LU factors of a large domain's system were a relief
//! fill's largest allocation (about 300 MB of the 1 GB heap peak of a hole 70 edges in radius).
//!
//! Limitation (inherent to fixed convex boundaries): a face whose three vertices all lie on
//! the outer loop *on the same side of the square* (an "ear" between two boundary edges)
//! becomes a zero-area triangle. Ear vertices are preferred as corners, which removes up to
//! four of them; [`uv_triangle_orientations`] reports any left.

use crate::mesh::Vec3;
use crate::mesh::topology::Topology;

use super::sparse::{Assembly, GmresSolution, SolveError, SparseMatrix, SpdSolver, gmres_solve_columns, lu_solve};

/// Largest `tan(θ/2)` used (θ → π at a nearly flat corner); larger values are clamped.
const TAN_HALF_MAX: f64 = 1e6;

/// Why a mean-value parameterization could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamError {
    #[error("the outer loop has {0} vertices; at least 3 are needed")]
    LoopTooShort(usize),
    #[error("outer loop vertex {0} is out of range")]
    VertexOutOfRange(u32),
    #[error("outer loop visits vertex {0} twice")]
    RepeatedVertex(u32),
    #[error("outer loop step {a} → {b} is not a boundary edge (the loop must be one whole boundary loop, in order)")]
    NotBoundaryEdge { a: u32, b: u32 },
    #[error("vertex {0} lies on a boundary other than the outer loop: the domain is not a disk")]
    OtherBoundary(u32),
    #[error("vertex {0} belongs to no face")]
    IsolatedVertex(u32),
    #[error("the domain is not a disk (Euler characteristic {0}, expected 1)")]
    NotADisk(i64),
    #[error("the outer loop has zero or non-finite length")]
    DegenerateLoop,
    #[error("mean-value system: {0}")]
    Solve(#[from] SolveError),
}

/// Side information about a parameterization.
#[derive(Debug, Clone, PartialEq)]
pub struct ParamStats {
    /// Vertices mapped to the square's corners (0,0), (1,0), (1,1), (0,1), in that order (the
    /// last one repeats the third for a 3-vertex loop).
    pub corners: [u32; 4],
    /// Interior vertices whose mean-value weights all vanished (only degenerate faces) and that
    /// fell back to uniform weights, plus skipped zero-length edge contributions.
    pub guarded: usize,
    /// GMRES steps of the two solves (u, v); `None` when the system went to the sparse LU
    /// (below [`ITERATIVE_MIN_UNKNOWNS`], with faer running in parallel, or when GMRES did not
    /// converge).
    pub iterations: Option<[usize; 2]>,
}

/// Maps the disk `topo` with outer boundary loop `outer` to the unit square (DESIGN §2.6); see
/// the module documentation. `outer` must be one entire boundary loop, in order, in either
/// direction; the result's orientation always matches the faces' (counter-clockwise faces get
/// positive signed area in (u, v)). Every vertex must belong to a face, and no vertex off
/// `outer` may lie on a boundary. All results are in `[0, 1]²` (clamped against rounding: the
/// interior values are convex combinations). O(V) assembly plus one sparse LU.
pub fn mean_value_unit_square(positions: &[Vec3], topo: &Topology, outer: &[u32]) -> Result<Vec<[f64; 2]>, ParamError> {
    mean_value_unit_square_with_stats(positions, topo, outer).map(|r| r.0)
}

/// [`mean_value_unit_square`] plus [`ParamStats`].
pub fn mean_value_unit_square_with_stats(
    positions: &[Vec3],
    topo: &Topology,
    outer: &[u32],
) -> Result<(Vec<[f64; 2]>, ParamStats), ParamError> {
    mean_value_map(positions, topo, outer, InteriorSolve::BySize)
}

/// How the interior system is solved.
#[derive(Clone, Copy, PartialEq)]
enum InteriorSolve {
    /// The LU below [`ITERATIVE_MIN_UNKNOWNS`], GMRES from there when faer is sequential.
    BySize,
    #[cfg(test)]
    Iterative,
    #[cfg(test)]
    Direct,
}

/// Interior vertices from which the map is solved iteratively. Below, the LU is faster and
/// its memory small: with 22k unknowns (a hole of radius 35 edges in a bumpy lattice) the map
/// takes 0.69 G instructions by LU against 1.27 G by GMRES. With 88k (radius 70) the LU is
/// still faster (0.6–0.8 s against 0.9–1.4 s on this VM) but holds about 300 MB, of which GMRES and its factor of
/// the symmetric system need a fraction: the fill's peak RSS 809 → 719 MB, 1.68 → 1.46 GB at
/// radius 100 (whole fill 9.5 → 9.7 s), and at radius 140 3.37 → 2.95 GB with the map 6.4 →
/// 4.0 s (the LU's cost grows faster than the iteration's).
const ITERATIVE_MIN_UNKNOWNS: usize = 50_000;

/// The map, with the interior system solved as `solve` says.
fn mean_value_map(
    positions: &[Vec3],
    topo: &Topology,
    outer: &[u32],
    solve: InteriorSolve,
) -> Result<(Vec<[f64; 2]>, ParamStats), ParamError> {
    let n = topo.vertex_count();
    let loop_ = validate_loop(topo, outer)?;
    let b = loop_.len();
    let mut on_outer = vec![false; n];
    for &v in &loop_ {
        on_outer[v as usize] = true;
    }
    let mut boundary_he = 0i64;
    for h in 0..topo.half_edge_count() as u32 {
        if topo.is_boundary_he(h) {
            boundary_he += 1;
        }
    }
    for v in 0..n as u32 {
        if topo.is_isolated(v) {
            return Err(ParamError::IsolatedVertex(v));
        }
        if topo.is_boundary_vertex(v) && !on_outer[v as usize] {
            return Err(ParamError::OtherBoundary(v));
        }
    }
    let f = topo.face_count() as i64;
    let euler = n as i64 - (3 * f + boundary_he) / 2 + f;
    if euler != 1 {
        return Err(ParamError::NotADisk(euler));
    }

    // --- boundary: arc length, corners, sides -------------------------------------------------
    let ear = |v: u32| topo.outgoing(v).count() == 1;
    // Start at the first ear (so it becomes corner 0), else at the loop's first vertex.
    let start = loop_.iter().position(|&v| ear(v)).unwrap_or(0);
    let lp: Vec<u32> = (0..b).map(|i| loop_[(start + i) % b]).collect();
    let mut s = vec![0.0; b + 1];
    for i in 0..b {
        let d = (positions[lp[(i + 1) % b] as usize] - positions[lp[i] as usize]).norm();
        s[i + 1] = s[i] + d;
    }
    let total = s[b];
    if !(total.is_finite() && total > 0.0) {
        return Err(ParamError::DegenerateLoop);
    }
    let mut uv = vec![[0.0f64; 2]; n];
    let mut corners = [lp[0]; 4];
    const Q: [[f64; 2]; 5] = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.0, 0.0]];
    if b == 3 {
        for i in 0..3 {
            uv[lp[i] as usize] = Q[i];
        }
        corners = [lp[0], lp[1], lp[2], lp[2]];
    } else {
        // corner indices c[0] = 0 < c[1] < c[2] < c[3] < b, c[4] = b
        let mut c = [0usize, 0, 0, 0, b];
        for k in 1..4 {
            let target = total * k as f64 / 4.0;
            let lo = c[k - 1] + 1;
            let hi = b - (4 - k); // leave room for the remaining corners
            let nearest = |pred: &dyn Fn(usize) -> bool| {
                (lo..=hi)
                    .filter(|&i| pred(i))
                    .min_by(|&i, &j| (s[i] - target).abs().total_cmp(&(s[j] - target).abs()).then(i.cmp(&j)))
            };
            let window = total / 8.0;
            c[k] = nearest(&|i| ear(lp[i]) && (s[i] - target).abs() <= window)
                .or_else(|| nearest(&|_| true))
                .unwrap_or(lo);
        }
        for k in 0..4 {
            corners[k] = lp[c[k]];
            let (s0, s1) = (s[c[k]], s[c[k + 1]]);
            let len = s1 - s0;
            let cnt = (c[k + 1] - c[k]) as f64;
            for i in c[k]..c[k + 1] {
                let t = if len > 0.0 { (s[i] - s0) / len } else { (i - c[k]) as f64 / cnt };
                let (a, e) = (Q[k], Q[k + 1]);
                uv[lp[i] as usize] = [a[0] + t * (e[0] - a[0]), a[1] + t * (e[1] - a[1])];
            }
        }
    }

    // --- interior: mean-value weights ---------------------------------------------------------
    let mut row_of = vec![u32::MAX; n];
    let mut free = Vec::new();
    for v in 0..n {
        if !on_outer[v] {
            row_of[v] = free.len() as u32;
            free.push(v as u32);
        }
    }
    let m = free.len();
    let mut guarded = 0usize;
    // (row, neighbour vertex, weight) before normalization
    let mut ent: Vec<(u32, u32, f64)> = Vec::with_capacity(6 * topo.face_count());
    let mut wsum = vec![0.0f64; m];
    for tri in topo.faces() {
        for ci in 0..3 {
            let i = tri[ci];
            let r = row_of[i as usize];
            if r == u32::MAX {
                continue;
            }
            let (j, k) = (tri[(ci + 1) % 3], tri[(ci + 2) % 3]);
            let u = positions[j as usize] - positions[i as usize];
            let v = positions[k as usize] - positions[i as usize];
            let (lu, lv) = (u.norm(), v.norm());
            if !(lu > 0.0 && lv > 0.0 && lu.is_finite() && lv.is_finite()) {
                guarded += 1;
                continue;
            }
            let den = lu * lv + u.dot(&v);
            let num = u.cross(&v).norm();
            let t = if den > num / TAN_HALF_MAX { num / den } else { TAN_HALF_MAX };
            if !t.is_finite() {
                guarded += 1;
                continue;
            }
            for (nb, l) in [(j, lu), (k, lv)] {
                let w = t / l;
                if w > 0.0 && w.is_finite() {
                    ent.push((r, nb, w));
                    wsum[r as usize] += w;
                }
            }
        }
    }
    // Fallback: uniform weights for rows that got nothing.
    for (r, &v) in free.iter().enumerate() {
        if wsum[r] > 0.0 {
            continue;
        }
        guarded += 1;
        for nb in topo.neighbors(v) {
            ent.push((r as u32, nb, 1.0));
            wsum[r] += 1.0;
        }
    }
    let mut iterations = None;
    if m > 0 {
        let iterative = match solve {
            // GMRES's many two-column solves run on faer's global parallelism, and with faer's
            // own threads they lose most to hand-offs (a 203k-vertex domain's map 1.5 s
            // sequential, 13.5 s with faer on rayon): the CLI and the service run faer
            // sequentially; a library caller that does not keeps the LU.
            InteriorSolve::BySize => m >= ITERATIVE_MIN_UNKNOWNS && faer::get_global_parallelism() == faer::Par::Seq,
            #[cfg(test)]
            InteriorSolve::Iterative => true,
            #[cfg(test)]
            InteriorSolve::Direct => false,
        };
        let solved = if iterative {
            solve_iteratively(&ent, &wsum, &row_of, &uv, m)?
        } else {
            None
        };
        let x = match solved {
            Some((x, steps)) => {
                iterations = Some(steps);
                x
            }
            None => {
                let mut trip = Vec::with_capacity(ent.len() + m);
                let mut rhs = vec![0.0; 2 * m];
                for r in 0..m {
                    trip.push((r, r, 1.0));
                }
                for &(r, nb, w) in &ent {
                    let w = w / wsum[r as usize];
                    let c = row_of[nb as usize];
                    if c == u32::MAX {
                        let t = uv[nb as usize];
                        rhs[r as usize] += w * t[0];
                        rhs[m + r as usize] += w * t[1];
                    } else {
                        trip.push((r as usize, c as usize, -w));
                    }
                }
                lu_solve(m, &trip, &rhs, 2)?
            }
        };
        for (r, &v) in free.iter().enumerate() {
            uv[v as usize] = [x[r].clamp(0.0, 1.0), x[m + r].clamp(0.0, 1.0)];
        }
    }
    Ok((
        uv,
        ParamStats {
            corners,
            guarded,
            iterations,
        },
    ))
}

/// GMRES steps of the u and v solves.
type GmresSteps = [usize; 2];

/// Relative residual at which the iterative solve stops (the LU's own is about 1e-15).
const GMRES_TOL: f64 = 1e-14;
/// Arnoldi steps per restart, and in all per coordinate (public cases and 88k-vertex domains
/// take 21–23).
const GMRES_RESTART: usize = 40;
const GMRES_MAX_STEPS: usize = 400;

/// The interior system with each row scaled by its weight sum, `wsumᵢ·xᵢ − Σ ω̃ᵢⱼ·xⱼ =
/// Σ_boundary ω̃ᵢⱼ·tⱼ` (`ω̃` the unnormalized mean-value weights of `ent`), by GMRES
/// preconditioned with the Dirichlet Laplacian of the symmetrized weights `(ω̃ᵢⱼ + ω̃ⱼᵢ)/2`:
/// symmetric positive definite (positive weights, the outer loop fixed) and equal to the
/// system where the weights are symmetric. u in `x[..m]`, v in `x[m..]`; `None` when the
/// preconditioner cannot be factored or a coordinate does not converge.
fn solve_iteratively(
    ent: &[(u32, u32, f64)],
    wsum: &[f64],
    row_of: &[u32],
    uv: &[[f64; 2]],
    m: usize,
) -> Result<Option<(Vec<f64>, GmresSteps)>, ParamError> {
    let mut trip = Vec::with_capacity(ent.len() + m);
    let mut sym = Assembly::new(m, true);
    let mut rhs = vec![0.0; 2 * m];
    for (r, &w) in wsum.iter().enumerate() {
        trip.push((r, r, w));
    }
    for &(r, nb, w) in ent {
        let (r, c) = (r as usize, row_of[nb as usize]);
        if c == u32::MAX {
            let t = uv[nb as usize];
            rhs[r] += w * t[0];
            rhs[m + r] += w * t[1];
            sym.add(r, r, w);
        } else {
            let c = c as usize;
            trip.push((r, c, -w));
            // (r, c) or (c, r), whichever is below the diagonal, gets −w/2 from each side
            sym.add(r, c, -0.5 * w);
            sym.add(c, r, -0.5 * w);
            sym.add(r, r, 0.5 * w);
            sym.add(c, c, 0.5 * w);
        }
    }
    let a = SparseMatrix::new(m, &trip)?;
    drop(trip);
    let Ok(pre) = SpdSolver::factor(sym) else {
        return Ok(None);
    };
    match gmres_solve_columns(&a, &pre, &rhs, 2, GMRES_TOL, GMRES_RESTART, GMRES_MAX_STEPS) {
        Ok(Some(GmresSolution { x, steps })) => Ok(Some((x, [steps[0], steps[1]]))),
        Ok(None) | Err(_) => Ok(None),
    }
}

/// Checks `outer` and returns it oriented along the boundary half-edges (surface on the left).
fn validate_loop(topo: &Topology, outer: &[u32]) -> Result<Vec<u32>, ParamError> {
    let n = topo.vertex_count();
    let b = outer.len();
    if b < 3 {
        return Err(ParamError::LoopTooShort(b));
    }
    let mut seen = vec![false; n];
    for &v in outer {
        if v as usize >= n {
            return Err(ParamError::VertexOutOfRange(v));
        }
        if std::mem::replace(&mut seen[v as usize], true) {
            return Err(ParamError::RepeatedVertex(v));
        }
    }
    // A manifold boundary vertex has exactly one outgoing boundary half-edge, stored first.
    let boundary_next = |v: u32| -> Option<u32> {
        if topo.is_boundary_vertex(v) {
            Some(topo.to(topo.vertex_half_edge(v)))
        } else {
            None
        }
    };
    let forward = boundary_next(outer[0]) == Some(outer[1]);
    let lp: Vec<u32> = if forward {
        outer.to_vec()
    } else {
        outer.iter().rev().copied().collect()
    };
    for i in 0..b {
        let (a, c) = (lp[i], lp[(i + 1) % b]);
        if boundary_next(a) != Some(c) {
            let (a, c) = if forward { (a, c) } else { (c, a) };
            return Err(ParamError::NotBoundaryEdge { a, b: c });
        }
    }
    Ok(lp)
}

/// Counts `(flipped, degenerate)` triangles of a 2-D map: doubled signed area below
/// `−tol` resp. within `±tol`, with `tol = 1e-14 · Σ|edge|²` (counter-clockwise = positive).
pub fn uv_triangle_orientations(uv: &[[f64; 2]], faces: &[[u32; 3]]) -> (usize, usize) {
    let mut flipped = 0;
    let mut degenerate = 0;
    for f in faces {
        let [a, b, c] = f.map(|v| uv[v as usize]);
        let (e1, e2) = ([b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]]);
        let a2 = e1[0] * e2[1] - e1[1] * e2[0];
        let l2 = e1[0] * e1[0] + e1[1] * e1[1] + e2[0] * e2[0] + e2[1] * e2[1] + (c[0] - b[0]).powi(2) + (c[1] - b[1]).powi(2);
        let tol = 1e-14 * l2;
        if !(a2.is_finite()) || a2.abs() <= tol {
            degenerate += 1;
        } else if a2 < 0.0 {
            flipped += 1;
        }
    }
    (flipped, degenerate)
}

/// Number of triangles that are not strictly positively oriented in `uv` (flipped or
/// zero-area, see [`uv_triangle_orientations`]); 0 for a valid parameterization.
pub fn flipped_triangles(uv: &[[f64; 2]], faces: &[[u32; 3]]) -> usize {
    let (f, d) = uv_triangle_orientations(uv, faces);
    f + d
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::generate::square_grid;

    /// The iterative solve reaches the LU's map (to 1e-11 in the unit square) on a bumpy,
    /// irregular disk whose mean-value weights are far from symmetric, in a few dozen steps.
    #[test]
    fn iterative_solve_agrees_with_the_lu() {
        let mut m = square_grid(30, 30, 1.0);
        for p in &mut m.positions {
            let (x, y) = (p.x, p.y);
            p.x += 0.3 * (1.7 * y).sin();
            p.y += 0.3 * (1.3 * x).cos();
            p.z = 2.0 * (0.4 * x).sin() * (0.5 * y).cos() + 0.05 * x * x;
        }
        let topo = Topology::build(m.positions.len(), &m.faces).unwrap();
        let outer = crate::mesh::holes::boundary_loops(&m, &topo).remove(0).vertices;
        let (it, stats) = mean_value_map(&m.positions, &topo, &outer, InteriorSolve::Iterative).unwrap();
        let (lu, direct) = mean_value_map(&m.positions, &topo, &outer, InteriorSolve::Direct).unwrap();
        let steps = stats.iterations.expect("the iterative solve converged");
        assert!(steps.iter().all(|&k| (1..=GMRES_MAX_STEPS).contains(&k)), "{steps:?}");
        assert_eq!(direct.iterations, None);
        let worst = it
            .iter()
            .zip(&lu)
            .map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs()))
            .fold(0.0, f64::max);
        assert!(worst < 1e-11, "iterative and LU maps differ by {worst:e}");
        assert_eq!(
            uv_triangle_orientations(&it, &m.faces),
            (0, 0),
            "the iterative map flips or degenerates a triangle"
        );
        // small systems take the LU
        let (_, auto) = mean_value_unit_square_with_stats(&m.positions, &topo, &outer).unwrap();
        assert_eq!(auto.iterations, None);
    }
}
