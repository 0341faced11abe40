//! Reconstruction of the hole from Laplacian coordinates (DESIGN §2.8), with the
//! low-frequency drift removed.
//!
//! The thesis solves the Dirichlet problem `Lc[I,I]·x_I = A_I·δ_I − Lc[I,B]·x_B`. Small biases
//! in the synthesized δ integrate into a sinking or bulging fill (a Poisson solve amplifies
//! wavelength λ by λ²). We instead minimize, over the hole vertices I,
//!
//! `Σ_{i∈I} |(Lc·x)_i − A_i·δ_i|² / A_i  +  μ · Σ_{i∈I} A_i·|x_i − r_i|²`
//!
//! where `r` is the reference low-pass surface (the coarse fill S).
//! A deviation of wavenumber k from the reference is kept with gain `k⁴ / (k⁴ + μ)`: relief at
//! the pattern scale passes, low frequencies follow the coarse fill. With `μ = k_c⁴` the
//! cut-off wavelength `2π/k_c` is set by the caller (three signature windows). At μ = 0 this is exactly the
//! thesis' Dirichlet solution (its normal equations). One sparse Cholesky factorization.

use crate::geometry::laplacian::DirichletSystem;
use crate::geometry::sparse::{SolveError, SpdSolver};
use crate::mesh::Vec3;

/// `μ` for a cut-off wavelength.
pub fn drift_weight(cutoff_wavelength: f64) -> f64 {
    let k = 2.0 * std::f64::consts::PI / cutoff_wavelength.max(f64::MIN_POSITIVE);
    k.powi(4)
}

/// An extra least-squares row `weight·|Σ_j c_j·x_j − target|²` over any vertices (free ones
/// are unknowns, fixed ones read from `x`).
#[derive(Clone, Debug)]
pub struct ExtraRow {
    pub entries: Vec<(u32, f64)>,
    pub target: Vec3,
    pub weight: f64,
}

/// Solves for the free vertices of `sys` (whose weights and areas come from S) and writes them
/// into `x` (whose fixed entries are the anchors). `delta` and `reference` are per vertex.
/// `extra` rows join the energy: the hole loop's own Laplacian rows, whose fixed loop vertex
/// and fixed outer ring meet the fill's first ring there — matching them to a full-ring
/// target gives tangent continuity across the seam (DESIGN §2.8 pitfall).
pub fn reconstruct(
    sys: &DirichletSystem,
    delta: &[Vec3],
    reference: &[Vec3],
    mu: f64,
    extra: &[ExtraRow],
    x: &mut [Vec3],
) -> Result<(), SolveError> {
    let n = sys.dim();
    // Rows of Lc restricted to free columns, and b_i = A_i δ_i − Lc[i,B]·x_B.
    let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for &(i, j, w) in &sys.lower {
        rows[i].push((j, w));
        if i != j {
            rows[j].push((i, w));
        }
    }
    let b = sys.rhs(delta, x);
    let mut trip: Vec<(usize, usize, f64)> = Vec::with_capacity(n * 40);
    let mut rhs = vec![Vec3::zeros(); n];
    for i in 0..n {
        let inv_a = 1.0 / sys.areas[i].max(f64::MIN_POSITIVE);
        let row = &rows[i];
        for &(j, lj) in row {
            rhs[j] += b[i] * (lj * inv_a);
            for &(k, lk) in row {
                if k <= j {
                    trip.push((j, k, lj * lk * inv_a));
                }
            }
        }
        let v = sys.free_vertices[i] as usize;
        trip.push((i, i, mu * sys.areas[i]));
        rhs[i] += reference[v] * (mu * sys.areas[i]);
    }
    for row in extra {
        let mut b = row.target;
        let mut free_part: Vec<(usize, f64)> = Vec::with_capacity(row.entries.len());
        for &(v, c) in &row.entries {
            match sys.row_of[v as usize] {
                u32::MAX => b -= x[v as usize] * c,
                r => free_part.push((r as usize, c)),
            }
        }
        for &(j, cj) in &free_part {
            rhs[j] += b * (cj * row.weight);
            for &(k, ck) in &free_part {
                if k <= j {
                    trip.push((j, k, cj * ck * row.weight));
                }
            }
        }
    }
    let solver = SpdSolver::new(n, &trip)?;
    let sol = solver.solve(&rhs)?;
    for (&v, p) in sys.free_vertices.iter().zip(sol) {
        x[v as usize] = p;
    }
    Ok(())
}

/// Fourth-order low-pass of a per-vertex field over a whole mesh (free boundary):
/// `(A + t·Lc·A⁻¹·Lc)·y = A·f`, gain `1/(1 + t·k⁴)`.
pub fn bilaplacian_lowpass(
    positions: &[Vec3],
    topo: &crate::mesh::topology::Topology,
    field: &[Vec3],
    t: f64,
) -> Result<Vec<Vec3>, SolveError> {
    let n = positions.len();
    let (lower, _) = crate::geometry::laplacian::cotan_matrix_lower(positions, topo);
    let areas = crate::geometry::laplacian::vertex_areas(positions, topo);
    let mean_area = areas.iter().sum::<f64>() / n.max(1) as f64;
    let area = |i: usize| areas[i].max(1e-12 * mean_area).max(f64::MIN_POSITIVE);
    let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for &(i, j, w) in &lower {
        rows[i].push((j, w));
        if i != j {
            rows[j].push((i, w));
        }
    }
    let mut trip: Vec<(usize, usize, f64)> = Vec::with_capacity(n * 40);
    for (k, row) in rows.iter().enumerate() {
        let s = t / area(k);
        for &(j, lj) in row {
            for &(i, li) in row {
                if i <= j {
                    trip.push((j, i, lj * li * s));
                }
            }
        }
    }
    let mut rhs = Vec::with_capacity(n);
    for i in 0..n {
        trip.push((i, i, area(i)));
        rhs.push(field[i] * area(i));
    }
    SpdSolver::new(n, &trip)?.solve(&rhs)
}
