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
/// are unknowns, fixed ones read from `x`); its target is given to [`Reconstruction::solve`].
#[derive(Clone, Debug)]
pub struct ExtraRow {
    pub entries: Vec<(u32, f64)>,
    pub weight: f64,
}

/// The reconstruction's normal equations over the free vertices of a [`DirichletSystem`]
/// (whose weights and areas come from S), factored once. The matrix depends only on S, `μ`
/// and the extra rows' coefficients, so it can be factored before the relief is synthesized.
/// `extra` rows join the energy: the hole loop's own Laplacian rows, whose fixed loop vertex
/// and fixed outer ring meet the fill's first ring there — matching them to a full-ring
/// target gives tangent continuity across the seam (DESIGN §2.8 pitfall).
pub struct Reconstruction {
    sys: DirichletSystem,
    /// Rows of `Lc` restricted to the free columns.
    rows: Vec<Vec<(usize, f64)>>,
    mu: f64,
    extra: Vec<ExtraRow>,
    solver: SpdSolver,
}

impl Reconstruction {
    pub fn new(sys: DirichletSystem, mu: f64, extra: Vec<ExtraRow>) -> Result<Self, SolveError> {
        let n = sys.dim();
        let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for &(i, j, w) in &sys.lower {
            rows[i].push((j, w));
            if i != j {
                rows[j].push((i, w));
            }
        }
        let mut trip: Vec<(usize, usize, f64)> = Vec::with_capacity(n * 40);
        for (i, row) in rows.iter().enumerate() {
            let inv_a = 1.0 / sys.areas[i].max(f64::MIN_POSITIVE);
            for &(j, lj) in row {
                for &(k, lk) in row {
                    if k <= j {
                        trip.push((j, k, lj * lk * inv_a));
                    }
                }
            }
            trip.push((i, i, mu * sys.areas[i]));
        }
        for row in &extra {
            let free_part: Vec<(usize, f64)> =
                row.entries.iter().filter(|&&(v, _)| sys.row_of[v as usize] != u32::MAX).map(|&(v, c)| (sys.row_of[v as usize] as usize, c)).collect();
            for &(j, cj) in &free_part {
                for &(k, ck) in &free_part {
                    if k <= j {
                        trip.push((j, k, cj * ck * row.weight));
                    }
                }
            }
        }
        let solver = SpdSolver::new(n, &trip)?;
        Ok(Reconstruction { sys, rows, mu, extra, solver })
    }

    /// Solves for the free vertices and writes them into `x` (whose fixed entries are the
    /// anchors). `delta` and `reference` are per vertex, `extra_targets` one per extra row.
    pub fn solve(&self, delta: &[Vec3], reference: &[Vec3], extra_targets: &[Vec3], x: &mut [Vec3]) -> Result<(), SolveError> {
        let sys = &self.sys;
        let n = sys.dim();
        if extra_targets.len() != self.extra.len() {
            return Err(SolveError::RhsSize { expected: self.extra.len(), got: extra_targets.len() });
        }
        // b_i = A_i δ_i − Lc[i,B]·x_B
        let b = sys.rhs(delta, x);
        let mut rhs = vec![Vec3::zeros(); n];
        for (i, row) in self.rows.iter().enumerate() {
            let inv_a = 1.0 / sys.areas[i].max(f64::MIN_POSITIVE);
            for &(j, lj) in row {
                rhs[j] += b[i] * (lj * inv_a);
            }
            let v = sys.free_vertices[i] as usize;
            rhs[i] += reference[v] * (self.mu * sys.areas[i]);
        }
        for (row, &target) in self.extra.iter().zip(extra_targets) {
            let mut b = target;
            for &(v, c) in &row.entries {
                if sys.row_of[v as usize] == u32::MAX {
                    b -= x[v as usize] * c;
                }
            }
            for &(v, c) in &row.entries {
                let r = sys.row_of[v as usize];
                if r != u32::MAX {
                    rhs[r as usize] += b * (c * row.weight);
                }
            }
        }
        let sol = self.solver.solve(&rhs)?;
        for (&v, p) in sys.free_vertices.iter().zip(sol) {
            x[v as usize] = p;
        }
        Ok(())
    }
}

/// Fourth-order low-pass of a per-vertex field over a whole mesh (free boundary):
/// `(A + t·Lc·A⁻¹·Lc)·y = A·f`, gain `1/(1 + t·k⁴)`; factored once, applied to any field.
pub struct BilaplacianLowpass {
    areas: Vec<f64>,
    solver: SpdSolver,
}

impl BilaplacianLowpass {
    pub fn new(positions: &[Vec3], topo: &crate::mesh::topology::Topology, t: f64) -> Result<Self, SolveError> {
        let n = positions.len();
        let (lower, _) = crate::geometry::laplacian::cotan_matrix_lower(positions, topo);
        let raw = crate::geometry::laplacian::vertex_areas(positions, topo);
        let mean_area = raw.iter().sum::<f64>() / n.max(1) as f64;
        let areas: Vec<f64> = raw.iter().map(|&a| a.max(1e-12 * mean_area).max(f64::MIN_POSITIVE)).collect();
        let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
        for &(i, j, w) in &lower {
            rows[i].push((j, w));
            if i != j {
                rows[j].push((i, w));
            }
        }
        let mut trip: Vec<(usize, usize, f64)> = Vec::with_capacity(n * 40);
        for (k, row) in rows.iter().enumerate() {
            let s = t / areas[k];
            for &(j, lj) in row {
                for &(i, li) in row {
                    if i <= j {
                        trip.push((j, i, lj * li * s));
                    }
                }
            }
        }
        for (i, &a) in areas.iter().enumerate() {
            trip.push((i, i, a));
        }
        Ok(BilaplacianLowpass { solver: SpdSolver::new(n, &trip)?, areas })
    }

    pub fn apply(&self, field: &[Vec3]) -> Result<Vec<Vec3>, SolveError> {
        let rhs: Vec<Vec3> = field.iter().zip(&self.areas).map(|(f, &a)| f * a).collect();
        self.solver.solve(&rhs)
    }
}
