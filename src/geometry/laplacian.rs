//! Cotangent Laplacian (DESIGN §2.5): half-edge cotangent weights, barycentric vertex areas,
//! Laplacian coordinates δ, the uniform fallback, and the Dirichlet system of the inverse
//! Laplacian (DESIGN §2.8).
//!
//! # Conventions
//! - Half-edge `h` of face `f` runs from corner `i` to corner `i + 1` (see
//!   [`Topology`]); its *opposite angle* is the angle at corner `i + 2`.
//! - `w[h] = ½·cot(angle opposite h)`; the weight of an edge is `w_ij = w[h] + w[opposite(h)]`
//!   `= ½(cot αᵢⱼ + cot βᵢⱼ)` (one term only on a boundary edge).
//! - The symmetric cotangent matrix is `Lc_ii = Σⱼ w_ij`, `Lc_ij = −w_ij`: positive
//!   semidefinite, constants in its null space (the *positive* convention, as in pmp's
//!   `laplace_matrix` up to sign).
//! - `|Ωᵢ|` = one third of the area of the faces around `i` (barycentric cell), so the
//!   Laplacian coordinates are `δ = A⁻¹·Lc·x` with `A = diag(|Ωᵢ|)`:
//!   `δᵢ = 1/(2|Ωᵢ|) · Σⱼ (cot αᵢⱼ + cot βᵢⱼ)(vᵢ − vⱼ)` (DESIGN §2.5).
//!
//! # Degenerate triangles
//! A triangle whose doubled area `|e₁ × e₂|` is below `DEGENERATE_REL · (|e₀|² + |e₁|² + |e₂|²)`
//! (or that has non-finite corners) contributes weight 0 and no area. A triangle whose largest
//! `|cot|` exceeds [`COT_MAX`] has its **three** cotangents scaled by the same factor
//! `COT_MAX / max|cot|`: every cotangent then lies in `[−COT_MAX, COT_MAX]`, and — unlike
//! clamping each one separately — the triangle's 3×3 stiffness block stays positive
//! semidefinite (the sign of `cot a·cot b + cot b·cot c + cot c·cot a = 1` is preserved), so
//! the Dirichlet system of §2.8 stays SPD. Both cases count as *guarded* triangles, returned
//! so that callers can report them (DESIGN §2.5: "guard … and report them").

use crate::mesh::Vec3;
use crate::mesh::topology::{NONE, Topology};

use super::sparse::{SolveError, SpdSolver};

/// Largest cotangent magnitude kept (angles below ≈ 0.057° or above ≈ 179.94°). See the module
/// documentation for how the clamp is applied.
pub const COT_MAX: f64 = 1e3;

/// Relative doubled-area threshold below which a triangle counts as zero-area.
const DEGENERATE_REL: f64 = 1e-14;

/// Cotangents of the angles at the three corners of triangle `(a, b, c)` (corner order),
/// guarded as described in the module docs. Returns `(cots, guarded)`; `cots` is all zeros for
/// a zero-area triangle.
#[inline]
fn triangle_cotangents(a: &Vec3, b: &Vec3, c: &Vec3) -> ([f64; 3], bool) {
    let p = [a, b, c];
    let cross = (b - a).cross(&(c - a)).norm();
    let l2: f64 = (0..3).map(|i| (p[(i + 1) % 3] - p[i]).norm_squared()).sum();
    if !(cross.is_finite() && l2.is_finite()) || cross <= DEGENERATE_REL * l2 {
        return ([0.0; 3], true);
    }
    let mut cots = [0.0; 3];
    for i in 0..3 {
        let u = p[(i + 1) % 3] - p[i];
        let v = p[(i + 2) % 3] - p[i];
        // cot θ = (u·v)/|u×v|, and |u×v| is twice the area for every corner.
        cots[i] = u.dot(&v) / cross;
    }
    let m = cots.iter().fold(0.0f64, |m, c| m.max(c.abs()));
    if m > COT_MAX {
        let s = COT_MAX / m;
        for c in &mut cots {
            *c *= s;
        }
        return (cots, true);
    }
    (cots, false)
}

/// Per half-edge `w[h] = ½·cot(angle opposite h in h's face)` (guarded, see module docs); the
/// weight of an interior edge is `w[h] + w[opposite(h)]`. The second value is the number of
/// guarded (zero-area or clamped) triangles. O(F).
pub fn cotan_weights(positions: &[Vec3], topo: &Topology) -> (Vec<f64>, usize) {
    let faces = topo.faces();
    let mut w = vec![0.0; faces.len() * 3];
    let mut guarded = 0;
    for (f, tri) in faces.iter().enumerate() {
        let [a, b, c] = tri.map(|v| &positions[v as usize]);
        let (cots, g) = triangle_cotangents(a, b, c);
        guarded += g as usize;
        // Half-edge 3f + i (corner i → i+1) is opposite corner i + 2.
        for i in 0..3 {
            w[3 * f + i] = 0.5 * cots[(i + 2) % 3];
        }
    }
    (w, guarded)
}

/// Barycentric vertex areas `|Ωᵢ|`: one third of the incident faces' areas (zero-area faces add
/// nothing; isolated vertices get 0). O(F).
pub fn vertex_areas(positions: &[Vec3], topo: &Topology) -> Vec<f64> {
    let mut area = vec![0.0; topo.vertex_count()];
    for tri in topo.faces() {
        let [a, b, c] = tri.map(|v| positions[v as usize]);
        let a3 = (b - a).cross(&(c - a)).norm() / 6.0;
        if a3.is_finite() {
            for &v in tri {
                area[v as usize] += a3;
            }
        }
    }
    area
}

/// `Σⱼ w_ij (vᵢ − vⱼ)` per vertex (i.e. `Lc·x`) from half-edge weights, O(F).
fn apply_cotan(positions: &[Vec3], topo: &Topology, w: &[f64]) -> Vec<Vec3> {
    let mut acc = vec![Vec3::zeros(); topo.vertex_count()];
    for (h, &wh) in w.iter().enumerate() {
        if wh == 0.0 {
            continue;
        }
        let (a, b) = (topo.from(h as u32) as usize, topo.to(h as u32) as usize);
        let d = (positions[a] - positions[b]) * wh;
        acc[a] += d;
        acc[b] -= d;
    }
    acc
}

/// Laplacian coordinates `δᵢ = 1/(2|Ωᵢ|) · Σⱼ (cot αᵢⱼ + cot βᵢⱼ)(vᵢ − vⱼ)` (DESIGN §2.5).
///
/// **Sign:** `δ ≈ 2H·n` with the *outward-pointing* `δ` on convex parts: on a sphere of radius
/// `r` whose faces are counter-clockwise seen from outside, `δ ≈ (2/r)·n_out` (it points from
/// the mean of the neighbours towards the vertex). It is minus the discrete Laplace–Beltrami
/// operator applied to the positions.
///
/// Boundary vertices get their one-sided value (sum over the existing faces only), which is
/// **not** a curvature estimate: the caller must mark them invalid (DESIGN §2.5). Vertices with
/// zero area (isolated, or only degenerate faces) get `δ = 0`. Guarded triangles are treated as
/// in [`cotan_weights`]; use [`laplacian_coordinates_guarded`] to also get their count.
pub fn laplacian_coordinates(positions: &[Vec3], topo: &Topology) -> Vec<Vec3> {
    laplacian_coordinates_guarded(positions, topo).0
}

/// [`laplacian_coordinates`] plus the number of guarded triangles (see [`cotan_weights`]).
pub fn laplacian_coordinates_guarded(positions: &[Vec3], topo: &Topology) -> (Vec<Vec3>, usize) {
    let (w, guarded) = cotan_weights(positions, topo);
    let areas = vertex_areas(positions, topo);
    let mut d = apply_cotan(positions, topo, &w);
    for (di, &a) in d.iter_mut().zip(&areas) {
        *di = if a > 0.0 { *di / a } else { Vec3::zeros() };
    }
    (d, guarded)
}

/// Uniform (graph) Laplacian `vᵢ − mean of the one-ring neighbours` — only a fallback
/// (DESIGN §2.5). Same sign convention as [`laplacian_coordinates`] (outward on convex parts),
/// but not scaled by area, so its magnitude is `≈ H·ℓ²/2`-like, not `2H`. Isolated vertices
/// get 0. O(F).
pub fn uniform_laplacian_coordinates(positions: &[Vec3], topo: &Topology) -> Vec<Vec3> {
    let n = topo.vertex_count();
    let mut sum = vec![Vec3::zeros(); n];
    let mut count = vec![0u32; n];
    for h in 0..topo.half_edge_count() as u32 {
        let o = topo.opposite(h);
        // Visit every undirected edge once.
        if o != NONE && o < h {
            continue;
        }
        let (a, b) = (topo.from(h) as usize, topo.to(h) as usize);
        sum[a] += positions[b];
        sum[b] += positions[a];
        count[a] += 1;
        count[b] += 1;
    }
    (0..n)
        .map(|i| {
            if count[i] > 0 {
                positions[i] - sum[i] / count[i] as f64
            } else {
                Vec3::zeros()
            }
        })
        .collect()
}

/// Lower triangle (`row ≥ col`) of the full symmetric cotangent matrix `Lc` as triplets
/// (duplicates to be summed), plus the guarded-triangle count. Ready for
/// [`SpdSolver::new`] after adding anchors or a mass term.
pub fn cotan_matrix_lower(positions: &[Vec3], topo: &Topology) -> (Vec<(usize, usize, f64)>, usize) {
    let (w, guarded) = cotan_weights(positions, topo);
    let n = topo.vertex_count();
    let mut diag = vec![0.0; n];
    let mut t = Vec::with_capacity(w.len() + n);
    for (h, &wh) in w.iter().enumerate() {
        if wh == 0.0 {
            continue;
        }
        let (a, b) = (topo.from(h as u32) as usize, topo.to(h as u32) as usize);
        diag[a] += wh;
        diag[b] += wh;
        t.push((a.max(b), a.min(b), -wh));
    }
    t.extend(diag.iter().enumerate().map(|(i, &d)| (i, i, d)));
    (t, guarded)
}

/// The Dirichlet problem of the inverse Laplacian (DESIGN §2.8) on a vertex set split into free
/// vertices `I` and fixed vertices `B`:
///
/// `Lc[I,I] · x_I = A_I·δ_I − Lc[I,B]·x_B`
///
/// with the cotangent matrix `Lc` and the barycentric areas `A` taken from one geometry (S's,
/// per §2.8). `Lc[I,I]` is symmetric positive definite when every connected group of free
/// vertices touches a fixed vertex through a non-zero weight.
///
/// Shape: the free vertices are numbered `0..free_vertices.len()` ("rows") in increasing vertex
/// order; `lower` holds the lower triangle of `Lc[I,I]` in row indices (duplicates to be summed,
/// as [`SpdSolver::new`] accepts), and `coupling` holds the non-zero entries of `Lc[I,B]` as
/// `(row, fixed vertex, value)`. Build once, factor once ([`DirichletSystem::solver`]), then
/// [`DirichletSystem::rhs`] / [`DirichletSystem::solve_into`] for any δ and anchors. All
/// vectors are indexed by *vertex* unless named "row".
#[derive(Debug, Clone)]
pub struct DirichletSystem {
    /// Vertex → row, or `u32::MAX` for a fixed vertex.
    pub row_of: Vec<u32>,
    /// Row → vertex (increasing).
    pub free_vertices: Vec<u32>,
    /// Lower-triangle triplets `(row, col, value)` of `Lc[I,I]` (duplicates summed by the
    /// solver).
    pub lower: Vec<(usize, usize, f64)>,
    /// Entries of `Lc[I,B]`: `(row, fixed vertex, value)` with `value = −w_ib` (duplicates
    /// possible, to be summed).
    pub coupling: Vec<(u32, u32, f64)>,
    /// Barycentric area `|Ωᵢ|` per row (from the weight geometry).
    pub areas: Vec<f64>,
    /// Guarded triangles of the weight geometry (see [`cotan_weights`]).
    pub guarded: usize,
}

impl DirichletSystem {
    /// Number of free vertices (system dimension).
    pub fn dim(&self) -> usize {
        self.free_vertices.len()
    }

    /// Factors `Lc[I,I]` (sparse Cholesky). Fails with
    /// [`SolveError::NotPositiveDefinite`] when a group of free vertices is not anchored.
    pub fn solver(&self) -> Result<SpdSolver, SolveError> {
        SpdSolver::new(self.dim(), &self.lower)
    }

    /// The right-hand side `A_I·δ_I − Lc[I,B]·x_B`, one entry per row. `delta` is read at free
    /// vertices and `positions` at fixed ones; both are indexed by vertex.
    pub fn rhs(&self, delta: &[Vec3], positions: &[Vec3]) -> Vec<Vec3> {
        let mut r: Vec<Vec3> = self
            .free_vertices
            .iter()
            .zip(&self.areas)
            .map(|(&v, &a)| delta[v as usize] * a)
            .collect();
        for &(row, b, val) in &self.coupling {
            r[row as usize] -= positions[b as usize] * val;
        }
        r
    }

    /// Solves for the free vertices with `solver` (from [`DirichletSystem::solver`]) and writes
    /// them into `positions` (fixed vertices are read, never written).
    pub fn solve_into(&self, solver: &SpdSolver, delta: &[Vec3], positions: &mut [Vec3]) -> Result<(), SolveError> {
        let rhs = self.rhs(delta, positions);
        let x = solver.solve(&rhs)?;
        for (&v, p) in self.free_vertices.iter().zip(x) {
            positions[v as usize] = p;
        }
        Ok(())
    }
}

/// Builds the [`DirichletSystem`] for the vertices with `is_free[v] == true` (length = vertex
/// count), with weights and areas from `positions_for_weights` (S's geometry in §2.8). O(F).
pub fn cotan_dirichlet_system(positions_for_weights: &[Vec3], topo: &Topology, is_free: &[bool]) -> DirichletSystem {
    let n = topo.vertex_count();
    let (w, guarded) = cotan_weights(positions_for_weights, topo);
    let all_areas = vertex_areas(positions_for_weights, topo);
    let mut row_of = vec![u32::MAX; n];
    let mut free_vertices = Vec::new();
    for (v, row) in row_of.iter_mut().enumerate() {
        if is_free.get(v).copied().unwrap_or(false) {
            *row = free_vertices.len() as u32;
            free_vertices.push(v as u32);
        }
    }
    let m = free_vertices.len();
    let mut diag = vec![0.0; m];
    let mut lower = Vec::with_capacity(w.len() + m);
    let mut coupling = Vec::new();
    for (h, &wh) in w.iter().enumerate() {
        if wh == 0.0 {
            continue;
        }
        let (a, b) = (topo.from(h as u32) as usize, topo.to(h as u32) as usize);
        match (row_of[a], row_of[b]) {
            (u32::MAX, u32::MAX) => {}
            (ra, u32::MAX) => {
                diag[ra as usize] += wh;
                coupling.push((ra, b as u32, -wh));
            }
            (u32::MAX, rb) => {
                diag[rb as usize] += wh;
                coupling.push((rb, a as u32, -wh));
            }
            (ra, rb) => {
                diag[ra as usize] += wh;
                diag[rb as usize] += wh;
                lower.push((ra.max(rb) as usize, ra.min(rb) as usize, -wh));
            }
        }
    }
    lower.extend(diag.iter().enumerate().map(|(i, &d)| (i, i, d)));
    let areas = free_vertices.iter().map(|&v| all_areas[v as usize]).collect();
    DirichletSystem {
        row_of,
        free_vertices,
        lower,
        coupling,
        areas,
        guarded,
    }
}
