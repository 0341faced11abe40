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
use crate::geometry::sparse::{Assembly, SolveError, SpdSolver};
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

/// The full rows of a symmetric `n × n` matrix given by its lower-triangle triplets.
fn symmetric_rows(n: usize, lower: &[(usize, usize, f64)]) -> Vec<Vec<(usize, f64)>> {
    let mut rows: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for &(i, j, w) in lower {
        rows[i].push((j, w));
        if i != j {
            rows[j].push((i, w));
        }
    }
    rows
}

/// Appends the lower triangle of `scale · rᵀr` for one sparse row `r` (its contribution to a
/// least-squares normal matrix).
fn push_row_square(row: &[(usize, f64)], scale: f64, matrix: &mut Assembly) {
    for &(j, lj) in row {
        for &(k, lk) in row {
            if k <= j {
                matrix.add(j, k, lj * lk * scale);
            }
        }
    }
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
        let rows = symmetric_rows(n, &sys.lower);
        let mut matrix = Assembly::new(n, true);
        for (i, row) in rows.iter().enumerate() {
            push_row_square(row, 1.0 / sys.areas[i].max(f64::MIN_POSITIVE), &mut matrix);
            matrix.add(i, i, mu * sys.areas[i]);
        }
        for row in &extra {
            let free_part: Vec<(usize, f64)> = row
                .entries
                .iter()
                .filter(|&&(v, _)| sys.row_of[v as usize] != u32::MAX)
                .map(|&(v, c)| (sys.row_of[v as usize] as usize, c))
                .collect();
            push_row_square(&free_part, row.weight, &mut matrix);
        }
        let solver = SpdSolver::factor(matrix)?;
        Ok(Reconstruction {
            sys,
            rows,
            mu,
            extra,
            solver,
        })
    }

    /// Solves for the free vertices and writes them into `x` (whose fixed entries are the
    /// anchors). `delta` and `reference` are per vertex, `extra_targets` one per extra row.
    pub fn solve(&self, delta: &[Vec3], reference: &[Vec3], extra_targets: &[Vec3], x: &mut [Vec3]) -> Result<(), SolveError> {
        let sys = &self.sys;
        let n = sys.dim();
        if extra_targets.len() != self.extra.len() {
            return Err(SolveError::RhsSize {
                expected: self.extra.len(),
                got: extra_targets.len(),
            });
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
        let mut matrix = Assembly::new(n, true);
        for (k, row) in symmetric_rows(n, &lower).iter().enumerate() {
            push_row_square(row, t / areas[k], &mut matrix);
        }
        for (i, &a) in areas.iter().enumerate() {
            matrix.add(i, i, a);
        }
        Ok(BilaplacianLowpass {
            solver: SpdSolver::factor(matrix)?,
            areas,
        })
    }

    pub fn apply(&self, field: &[Vec3]) -> Result<Vec<Vec3>, SolveError> {
        let rhs: Vec<Vec3> = field.iter().zip(&self.areas).map(|(f, &a)| f * a).collect();
        self.solver.solve(&rhs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::laplacian::{cotan_dirichlet_system, laplacian_coordinates};
    use crate::mesh::generate::square_grid;
    use crate::mesh::topology::Topology;

    /// A 41×41 grid with a smooth bump, its topology and the free (interior) vertices.
    fn bumpy_grid() -> (Vec<Vec3>, Topology, Vec<bool>) {
        let mut m = square_grid(40, 40, 1.0);
        for p in &mut m.positions {
            p.z = 2.0 * (-((p.x - 20.0).powi(2) + (p.y - 20.0).powi(2)) / 60.0).exp();
        }
        let topo = Topology::build(m.positions.len(), &m.faces).unwrap();
        let free = (0..m.positions.len() as u32).map(|v| !topo.is_boundary_vertex(v)).collect();
        (m.positions, topo, free)
    }

    fn max_error(a: &[Vec3], b: &[Vec3]) -> f64 {
        a.iter().zip(b).map(|(p, q)| (p - q).norm()).fold(0.0, f64::max)
    }

    /// With μ = 0 the normal equations are the thesis' Dirichlet problem: a mesh's own δ with
    /// its boundary anchored gives the mesh back, from any start, whatever the reference.
    #[test]
    fn without_drift_weight_the_mesh_returns_from_its_own_laplacians() {
        let (pos, topo, free) = bumpy_grid();
        let delta = laplacian_coordinates(&pos, &topo);
        let rec = Reconstruction::new(cotan_dirichlet_system(&pos, &topo, &free), 0.0, Vec::new()).unwrap();
        let mut x: Vec<Vec3> = pos
            .iter()
            .zip(&free)
            .map(|(p, &f)| if f { Vec3::new(5.0, -1.0, 3.0) } else { *p })
            .collect();
        let far = vec![Vec3::new(100.0, 100.0, 100.0); pos.len()];
        rec.solve(&delta, &far, &[], &mut x).unwrap();
        assert!(max_error(&x, &pos) < 1e-8, "round trip error {}", max_error(&x, &pos));
    }

    /// The drift weight pulls toward the reference: with δ = 0 (a membrane) and the flat grid
    /// as reference, μ = 0 gives the membrane over the anchors (lifted by 1), and the anchors'
    /// influence reaches ≈ μ^(−1/4) inward: at the centre, 20 edges from them, μ = 10⁻⁴
    /// (reach 10) keeps part of the lift, μ = 10⁻² (reach 3) and μ = 1 almost none. (The
    /// fourth-order energy may overshoot a little: it has no maximum principle.)
    #[test]
    fn drift_weight_pulls_toward_the_reference() {
        let (pos, topo, free) = bumpy_grid();
        let zero = vec![Vec3::zeros(); pos.len()];
        // anchors: the boundary lifted by 1; reference: the flat grid at z = 0
        let anchored: Vec<Vec3> = pos
            .iter()
            .zip(&free)
            .map(|(p, &f)| if f { *p } else { Vec3::new(p.x, p.y, 1.0) })
            .collect();
        let flat: Vec<Vec3> = pos.iter().map(|p| Vec3::new(p.x, p.y, 0.0)).collect();
        let centre = pos
            .iter()
            .position(|p| (p.x - 20.0).abs() < 1e-9 && (p.y - 20.0).abs() < 1e-9)
            .unwrap();
        let mut heights = Vec::new();
        for mu in [0.0, 1e-4, 1e-2, 1.0] {
            let rec = Reconstruction::new(cotan_dirichlet_system(&flat, &topo, &free), mu, Vec::new()).unwrap();
            let mut x = anchored.clone();
            rec.solve(&zero, &flat, &[], &mut x).unwrap();
            heights.push(x[centre].z);
        }
        assert!((heights[0] - 1.0).abs() < 1e-8, "membrane over anchors at 1: {heights:?}");
        assert!(
            heights[1] > 0.1 && heights[1] < 0.9,
            "μ = 1e-4 should keep part of the lift: {heights:?}"
        );
        assert!(
            heights[2].abs() < 0.05 && heights[3].abs() < 0.01,
            "a strong pull keeps the reference: {heights:?}"
        );
    }

    /// An extra row's target is met when it is consistent with the mesh: the loop rows of the
    /// relief fill, here the Laplacian rows of two interior vertices with their own δ.
    #[test]
    fn consistent_extra_rows_keep_the_round_trip() {
        let (pos, topo, free) = bumpy_grid();
        let delta = laplacian_coordinates(&pos, &topo);
        let (lower, _) = crate::geometry::laplacian::cotan_matrix_lower(&pos, &topo);
        let areas = crate::geometry::laplacian::vertex_areas(&pos, &topo);
        let mut rows = Vec::new();
        let mut targets = Vec::new();
        for v in [300u32, 900] {
            // row v of Lc: −Σ w (x_u − x_v) = (Lc x)_v, and A_v δ_v is its value on the mesh
            let mut entries = Vec::new();
            for &(i, j, w) in &lower {
                if i == v as usize {
                    entries.push((j as u32, w));
                } else if j == v as usize {
                    entries.push((i as u32, w));
                }
            }
            let value: Vec3 = entries.iter().map(|&(u, w)| pos[u as usize] * w).sum();
            targets.push(value);
            rows.push(ExtraRow {
                entries,
                weight: 1.0 / areas[v as usize],
            });
        }
        let rec = Reconstruction::new(cotan_dirichlet_system(&pos, &topo, &free), 0.0, rows).unwrap();
        let mut x: Vec<Vec3> = pos.iter().zip(&free).map(|(p, &f)| if f { Vec3::zeros() } else { *p }).collect();
        rec.solve(&delta, &pos, &targets, &mut x).unwrap();
        assert!(max_error(&x, &pos) < 1e-8, "round trip error {}", max_error(&x, &pos));
        assert!(
            rec.solve(&delta, &pos, &targets[..1], &mut x).is_err(),
            "a missing target is an error"
        );
    }

    /// The low-pass has gain 1 at wavenumber 0 and `1/(1 + t·k⁴)` for a wave: on the grid a
    /// constant passes, and a sine across the grid is damped by the predicted factor.
    #[test]
    fn bilaplacian_lowpass_gain_follows_one_over_one_plus_t_k4() {
        let m = square_grid(60, 60, 1.0);
        let topo = Topology::build(m.positions.len(), &m.faces).unwrap();
        let wavelength = 15.0;
        let k = 2.0 * std::f64::consts::PI / wavelength;
        let t = 1.0 / k.powi(4); // predicted gain 1/2
        let lp = BilaplacianLowpass::new(&m.positions, &topo, t).unwrap();
        let constant = vec![Vec3::new(1.0, -2.0, 0.5); m.positions.len()];
        assert!(max_error(&lp.apply(&constant).unwrap(), &constant) < 1e-9);
        let wave: Vec<Vec3> = m.positions.iter().map(|p| Vec3::new((k * p.x).sin(), 0.0, 0.0)).collect();
        let out = lp.apply(&wave).unwrap();
        // away from the free boundary, the ratio of the output to the input
        let (mut num, mut den) = (0.0, 0.0);
        for (p, (o, w)) in m.positions.iter().zip(out.iter().zip(&wave)) {
            if (20.0..=40.0).contains(&p.x) && (20.0..=40.0).contains(&p.y) {
                num += o.x * w.x;
                den += w.x * w.x;
            }
        }
        let gain = num / den;
        assert!((gain - 0.5).abs() < 0.05, "gain {gain}, predicted 0.5");
    }
}
