//! Thin, typed wrappers over faer 0.24's sparse solvers: [`SpdSolver`] (sparse Cholesky,
//! `LLᵀ`) for the symmetric positive definite Dirichlet systems of DESIGN §2.8 and §2.4.3, and
//! [`lu_solve`] (sparse LU with partial pivoting) for the non-symmetric mean-value system of
//! DESIGN §2.6, with [`gmres_solve_columns`] (preconditioned by an [`SpdSolver`]) for that
//! system on large domains.
//!
//! Matrices are given as `(row, col, value)` triplets, or added entry by entry to an
//! [`Assembly`]; duplicates are summed (faer's `try_new_from_triplets` semantics), so
//! assembly can simply add one contribution per half-edge.
//!
//! # Parallelism
//! faer reads its *process-wide* parallelism setting (`faer::set_global_parallelism`) in every
//! factorization and solve. Library code never changes it: our systems are per hole and small
//! enough that the pipeline parallelizes across holes with rayon instead. A binary that wants
//! strictly sequential solves calls `faer::set_global_parallelism(faer::Par::Seq)` once at
//! start-up (faer's default is `Par::rayon(0)`, which runs inside the current rayon pool and is
//! safe from rayon worker threads).
//!
//! # Errors
//! Nothing here panics on bad numeric input: out-of-range indices, non-finite entries,
//! semidefinite or indefinite matrices, singular matrices and non-finite solutions are all
//! reported as [`SolveError`].

use faer::linalg::solvers::Solve;
use faer::sparse::linalg::LltError as FaerLltError;
use faer::sparse::linalg::LuError as FaerLuError;
use faer::sparse::linalg::solvers::{Llt, Lu, SymbolicLlt, SymbolicLu};
use faer::sparse::{SparseColMat, SymbolicSparseColMat};
use faer::{Mat, Side};

use crate::mesh::Vec3;

/// Failure of a sparse factorization or solve.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SolveError {
    /// Cholesky met a non-positive pivot: the matrix is only semidefinite (e.g. a Laplacian
    /// component without any anchored vertex) or indefinite. `index` is the pivot's position in
    /// the solver's fill-reducing order, not necessarily a row of the input.
    #[error("matrix is not positive definite (non-positive pivot at position {index} of the elimination order)")]
    NotPositiveDefinite { index: usize },
    /// LU found no usable pivot: the matrix is structurally singular.
    #[error("matrix is singular (no pivot found at step {index})")]
    Singular { index: usize },
    /// A triplet lies outside the `n × n` matrix.
    #[error("entry ({row}, {col}) lies outside the {n}×{n} matrix")]
    IndexOutOfRange { row: usize, col: usize, n: usize },
    /// A triplet value is NaN or infinite.
    #[error("matrix entry ({row}, {col}) is not finite")]
    NonFiniteEntry { row: usize, col: usize },
    /// The right-hand side has the wrong size.
    #[error("right-hand side has {got} values, expected {expected}")]
    RhsSize { expected: usize, got: usize },
    /// The right-hand side contains NaN or infinite values.
    #[error("right-hand side is not finite")]
    NonFiniteRhs,
    /// The solution contains NaN or infinite values (numerically singular or extremely
    /// ill-conditioned matrix).
    #[error("solution is not finite (matrix numerically singular or ill-conditioned)")]
    NonFiniteSolution,
    /// Any other failure reported by faer (allocation failure, index overflow).
    #[error("sparse solver failure: {0}")]
    Backend(String),
}

/// A sparse matrix summed as it is assembled: each entry's contributions are added in the
/// order they arrive, and only the distinct entries are kept. The least-squares systems of
/// the fill (bi-Laplacians, `LᵀA⁻¹L` normal equations) arrive as ~30 duplicate-heavy
/// contributions per row; kept as triplets (24 bytes each) and then copied once more for
/// the column sort, they were the largest allocation of a relief fill (massif: 87 MB of a
/// 35-edge hole's 308 MB heap peak), where the distinct entries take about a tenth of that.
///
/// With `lower_only`, entries strictly above the diagonal are validated and dropped (the
/// [`SpdSolver`] reads the lower triangle).
pub struct Assembly {
    n: usize,
    lower_only: bool,
    /// Per column, the distinct rows with their sums, in order of first arrival.
    columns: Vec<Vec<(u32, f64)>>,
    /// Row → position maps of the columns longer than [`Assembly::SCAN`] (a high-valence
    /// vertex, the pole of a UV sphere), which a linear search would make quadratic.
    index: std::collections::HashMap<usize, std::collections::HashMap<u32, u32>>,
    /// The first invalid contribution, reported when the matrix is built.
    error: Option<SolveError>,
}

impl Assembly {
    /// Column length up to which a contribution finds its entry by linear search.
    const SCAN: usize = 32;

    pub fn new(n: usize, lower_only: bool) -> Self {
        Assembly {
            n,
            lower_only,
            columns: vec![Vec::new(); n],
            index: std::collections::HashMap::new(),
            error: None,
        }
    }

    /// The assembly of `triplets`, in their order.
    pub fn from_triplets(n: usize, triplets: &[(usize, usize, f64)], lower_only: bool) -> Self {
        let mut a = Assembly::new(n, lower_only);
        for &(row, col, val) in triplets {
            a.add(row, col, val);
        }
        a
    }

    /// Adds `val` to entry `(row, col)`. An index outside the matrix or a non-finite value is
    /// recorded (the first one is the error of [`Assembly::into_matrix`]) and skipped.
    pub fn add(&mut self, row: usize, col: usize, val: f64) {
        if self.error.is_some() {
            return;
        }
        if row >= self.n || col >= self.n {
            self.error = Some(SolveError::IndexOutOfRange { row, col, n: self.n });
            return;
        }
        if !val.is_finite() {
            self.error = Some(SolveError::NonFiniteEntry { row, col });
            return;
        }
        if self.lower_only && row < col {
            return;
        }
        let column = &mut self.columns[col];
        let r = row as u32;
        let at = if column.len() <= Assembly::SCAN {
            column.iter().position(|e| e.0 == r)
        } else {
            let map = self
                .index
                .entry(col)
                .or_insert_with(|| column.iter().enumerate().map(|(i, e)| (e.0, i as u32)).collect());
            let at = map.get(&r).map(|&i| i as usize);
            if at.is_none() {
                map.insert(r, column.len() as u32);
            }
            at
        };
        match at {
            Some(i) => column[i].1 += val,
            None => column.push((r, val)),
        }
    }

    /// The faer matrix (each column's rows sorted; with `lower`, only its lower triangle), or
    /// the first invalid contribution.
    fn into_matrix(self, lower: bool) -> Result<SparseColMat<usize, f64>, SolveError> {
        if let Some(e) = self.error {
            return Err(e);
        }
        drop(self.index);
        let nnz = self.columns.iter().map(Vec::len).sum();
        let mut col_ptr = Vec::with_capacity(self.n + 1);
        let mut row_idx = Vec::with_capacity(nnz);
        let mut values = Vec::with_capacity(nnz);
        col_ptr.push(0usize);
        for (c, mut column) in self.columns.into_iter().enumerate() {
            if lower && !self.lower_only {
                column.retain(|p| p.0 as usize >= c);
            }
            // rows are distinct: an unstable sort gives the one order
            column.sort_unstable_by_key(|p| p.0);
            row_idx.extend(column.iter().map(|p| p.0 as usize));
            values.extend(column.iter().map(|p| p.1));
            col_ptr.push(row_idx.len());
        }
        let symbolic = SymbolicSparseColMat::new_checked(self.n, self.n, col_ptr, None, row_idx);
        Ok(SparseColMat::new(symbolic, values))
    }
}

/// Checks triplets against `n` and builds the faer matrix (duplicates summed, in input order;
/// see [`Assembly`]). With `lower_only`, entries strictly above the diagonal are dropped.
fn build_matrix(n: usize, triplets: &[(usize, usize, f64)], lower_only: bool) -> Result<SparseColMat<usize, f64>, SolveError> {
    Assembly::from_triplets(n, triplets, lower_only).into_matrix(false)
}

fn check_rhs(rhs: &[f64], expected: usize) -> Result<(), SolveError> {
    if rhs.len() != expected {
        return Err(SolveError::RhsSize { expected, got: rhs.len() });
    }
    if rhs.iter().any(|x| !x.is_finite()) {
        return Err(SolveError::NonFiniteRhs);
    }
    Ok(())
}

/// Copies column-major `rhs` (n×k) into a faer matrix.
fn to_mat(rhs: &[f64], n: usize, k: usize) -> Mat<f64> {
    Mat::from_fn(n, k, |i, j| rhs[j * n + i])
}

/// Copies a faer n×k matrix into column-major storage, failing on non-finite values.
fn from_mat(x: &Mat<f64>) -> Result<Vec<f64>, SolveError> {
    let (n, k) = (x.nrows(), x.ncols());
    let mut out = Vec::with_capacity(n * k);
    for j in 0..k {
        for i in 0..n {
            let v = x[(i, j)];
            if !v.is_finite() {
                return Err(SolveError::NonFiniteSolution);
            }
            out.push(v);
        }
    }
    Ok(out)
}

/// A sparse Cholesky (`LLᵀ`, AMD ordering, simplicial or supernodal chosen by faer) of a
/// symmetric positive definite matrix, factored once and reused for any number of right-hand
/// sides (DESIGN §2.8: one factorization, three right-hand sides x, y, z).
#[derive(Debug, Clone)]
pub struct SpdSolver {
    n: usize,
    /// `None` only for the empty (0×0) system.
    llt: Option<Llt<usize, f64>>,
}

impl SpdSolver {
    /// Factors the `n × n` symmetric matrix given by `triplets` `(row, col, value)`.
    ///
    /// Duplicates are summed. Either the **full** symmetric matrix or only its **lower**
    /// triangle (`row ≥ col`) may be given: entries strictly above the diagonal are ignored
    /// (so an upper-only assembly would be wrong). Indices and values are validated.
    pub fn new(n: usize, triplets: &[(usize, usize, f64)]) -> Result<Self, SolveError> {
        Self::factor(Assembly::from_triplets(n, triplets, true))
    }

    /// Factors the symmetric matrix of an [`Assembly`] (its lower triangle; an assembly made
    /// with `lower_only` keeps nothing else).
    pub fn factor(assembly: Assembly) -> Result<Self, SolveError> {
        let n = assembly.n;
        let a = assembly.into_matrix(true)?;
        if n == 0 {
            return Ok(SpdSolver { n, llt: None });
        }
        let symbolic = SymbolicLlt::try_new(a.symbolic(), Side::Lower).map_err(|e| SolveError::Backend(format!("{e:?}")))?;
        let llt = Llt::try_new_with_symbolic(symbolic, a.as_ref(), Side::Lower).map_err(|e| match e {
            FaerLltError::Numeric(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }) => {
                SolveError::NotPositiveDefinite { index }
            }
            FaerLltError::Generic(g) => SolveError::Backend(format!("{g:?}")),
        })?;
        Ok(SpdSolver { n, llt: Some(llt) })
    }

    /// Dimension of the system.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Solves `A·X = R` for three right-hand sides at once, one [`Vec3`] per row (the x, y and
    /// z columns of DESIGN §2.8). Fails on a wrong length, non-finite input or a non-finite
    /// solution.
    pub fn solve(&self, rhs: &[Vec3]) -> Result<Vec<Vec3>, SolveError> {
        if rhs.len() != self.n {
            return Err(SolveError::RhsSize {
                expected: self.n,
                got: rhs.len(),
            });
        }
        let mut flat = Vec::with_capacity(3 * self.n);
        for c in 0..3 {
            flat.extend(rhs.iter().map(|r| r[c]));
        }
        let x = self.solve_columns(&flat, 3)?;
        let n = self.n;
        Ok((0..n).map(|i| Vec3::new(x[i], x[n + i], x[2 * n + i])).collect())
    }

    /// Solves `A·X = R` for `k` right-hand sides stored column-major (`rhs[j·n + i]` is row `i`
    /// of column `j`); the result uses the same layout.
    pub fn solve_columns(&self, rhs: &[f64], k: usize) -> Result<Vec<f64>, SolveError> {
        check_rhs(rhs, self.n * k)?;
        let Some(llt) = &self.llt else { return Ok(Vec::new()) };
        if k == 0 {
            return Ok(Vec::new());
        }
        let b = to_mat(rhs, self.n, k);
        let x = llt.solve(&b);
        from_mat(&x)
    }
}

/// A sparse LU factorization (partial pivoting, COLAMD ordering) of a general square matrix.
#[derive(Debug, Clone)]
pub struct LuSolver {
    n: usize,
    lu: Option<Lu<usize, f64>>,
}

impl LuSolver {
    /// Factors the `n × n` matrix given by `triplets` `(row, col, value)`; duplicates summed.
    pub fn new(n: usize, triplets: &[(usize, usize, f64)]) -> Result<Self, SolveError> {
        let a = build_matrix(n, triplets, false)?;
        if n == 0 {
            return Ok(LuSolver { n, lu: None });
        }
        let symbolic = SymbolicLu::try_new(a.symbolic()).map_err(|e| SolveError::Backend(format!("{e:?}")))?;
        let lu = Lu::try_new_with_symbolic(symbolic, a.as_ref()).map_err(|e| match e {
            FaerLuError::SymbolicSingular { index } => SolveError::Singular { index },
            FaerLuError::Generic(g) => SolveError::Backend(format!("{g:?}")),
        })?;
        Ok(LuSolver { n, lu: Some(lu) })
    }

    /// Dimension of the system.
    pub fn dim(&self) -> usize {
        self.n
    }

    /// Solves `A·X = R` for `k` column-major right-hand sides (layout as
    /// [`SpdSolver::solve_columns`]).
    pub fn solve_columns(&self, rhs: &[f64], k: usize) -> Result<Vec<f64>, SolveError> {
        check_rhs(rhs, self.n * k)?;
        let Some(lu) = &self.lu else { return Ok(Vec::new()) };
        if k == 0 {
            return Ok(Vec::new());
        }
        let b = to_mat(rhs, self.n, k);
        let x = lu.solve(&b);
        from_mat(&x)
    }
}

/// One-shot sparse LU solve of the non-symmetric `n × n` system given by `triplets`
/// (duplicates summed) for `k` column-major right-hand sides (`rhs[j·n + i]`). Used for the
/// mean-value parameterization (DESIGN §2.6). Numerically singular matrices surface as
/// [`SolveError::NonFiniteSolution`].
pub fn lu_solve(n: usize, triplets: &[(usize, usize, f64)], rhs: &[f64], k: usize) -> Result<Vec<f64>, SolveError> {
    check_rhs(rhs, n * k)?;
    LuSolver::new(n, triplets)?.solve_columns(rhs, k)
}

/// A general square sparse matrix for products (the operator of [`gmres_solve_columns`]).
pub struct SparseMatrix {
    a: SparseColMat<usize, f64>,
}

impl SparseMatrix {
    /// The `n × n` matrix of `triplets` (duplicates summed, indices and values checked).
    pub fn new(n: usize, triplets: &[(usize, usize, f64)]) -> Result<Self, SolveError> {
        Ok(SparseMatrix {
            a: build_matrix(n, triplets, false)?,
        })
    }

    pub fn dim(&self) -> usize {
        self.a.nrows()
    }

    /// `out = A·x`.
    fn mul(&self, x: &[f64], out: &mut [f64]) {
        out.fill(0.0);
        let (ptr, rows, vals) = (self.a.symbolic().col_ptr(), self.a.symbolic().row_idx(), self.a.val());
        for (c, &xc) in x.iter().enumerate() {
            for k in ptr[c]..ptr[c + 1] {
                out[rows[k]] += vals[k] * xc;
            }
        }
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// What [`gmres_solve_columns`] found: the solutions (column-major) and each column's number
/// of Arnoldi steps.
#[derive(Debug, PartialEq)]
pub struct GmresSolution {
    pub x: Vec<f64>,
    pub steps: Vec<usize>,
}

/// One right-hand side's state in [`gmres_solve_columns`]: the current solution and, within a
/// restart cycle, the Arnoldi basis, the rotated Hessenberg matrix and the residual estimates.
struct GmresColumn {
    x: Vec<f64>,
    target: f64,
    v: Vec<Vec<f64>>,
    h: Vec<Vec<f64>>,
    cs: Vec<f64>,
    sn: Vec<f64>,
    g: Vec<f64>,
    /// Arnoldi steps taken in this cycle; the cycle is over when `open` is false.
    cols: usize,
    open: bool,
    steps: usize,
    converged: bool,
}

/// Solves `A·X = B` for `k` column-major right-hand sides by restarted GMRES (Saad & Schultz
/// 1986), right-preconditioned with the Cholesky factor of an SPD approximation `m` of `A`, so
/// that the residual minimized is the true one, `|b − A·x|`. A column stops when its residual
/// is at most `tol·|b|`; `None` when one does not get there in `max_iter` Arnoldi steps. The
/// columns advance in lockstep so that each step's preconditioner solves are one multi-column
/// solve. Sequential and in a fixed order: the result does not depend on the thread count.
pub fn gmres_solve_columns(
    a: &SparseMatrix,
    m: &SpdSolver,
    b: &[f64],
    k: usize,
    tol: f64,
    restart: usize,
    max_iter: usize,
) -> Result<Option<GmresSolution>, SolveError> {
    let n = a.dim();
    check_rhs(b, n * k)?;
    if m.dim() != n {
        return Err(SolveError::RhsSize { expected: n, got: m.dim() });
    }
    let restart = restart.max(1);
    let mut cols: Vec<GmresColumn> = (0..k)
        .map(|c| {
            let bc = &b[c * n..(c + 1) * n];
            GmresColumn {
                x: vec![0.0; n],
                target: tol * dot(bc, bc).sqrt(),
                v: Vec::new(),
                h: vec![vec![0.0; restart]; restart + 1],
                cs: vec![0.0; restart],
                sn: vec![0.0; restart],
                g: vec![0.0; restart + 1],
                cols: 0,
                open: false,
                steps: 0,
                converged: false,
            }
        })
        .collect();
    let mut r = vec![0.0; n];
    let mut w = vec![0.0; n];
    loop {
        // true residuals; a cycle starts for every column that is not there yet
        for (c, col) in cols.iter_mut().enumerate().filter(|(_, col)| !col.converged) {
            a.mul(&col.x, &mut r);
            for (ri, bi) in r.iter_mut().zip(&b[c * n..(c + 1) * n]) {
                *ri = bi - *ri;
            }
            let beta = dot(&r, &r).sqrt();
            if !beta.is_finite() {
                return Err(SolveError::NonFiniteSolution);
            }
            if beta <= col.target {
                col.converged = true;
                continue;
            }
            if col.steps >= max_iter {
                return Ok(None);
            }
            col.v = vec![r.iter().map(|ri| ri / beta).collect()];
            col.g.fill(0.0);
            col.g[0] = beta;
            col.cols = 0;
            col.open = true;
        }
        if cols.iter().all(|c| c.converged) {
            let steps = cols.iter().map(|c| c.steps).collect();
            return Ok(Some(GmresSolution {
                x: cols.into_iter().flat_map(|c| c.x).collect(),
                steps,
            }));
        }
        // Arnoldi on A·M⁻¹ (modified Gram–Schmidt, Givens rotations), the open columns together
        while cols.iter().any(|c| c.open) {
            let open: Vec<usize> = (0..k).filter(|&c| cols[c].open).collect();
            let stacked: Vec<f64> = open.iter().flat_map(|&c| cols[c].v[cols[c].cols].iter().copied()).collect();
            let z = m.solve_columns(&stacked, open.len())?;
            for (zi, &c) in open.iter().enumerate() {
                let col = &mut cols[c];
                let j = col.cols;
                a.mul(&z[zi * n..(zi + 1) * n], &mut w);
                for (i, vi) in col.v.iter().enumerate() {
                    let hij = dot(&w, vi);
                    col.h[i][j] = hij;
                    for (wk, vk) in w.iter_mut().zip(vi) {
                        *wk -= hij * vk;
                    }
                }
                let hnext = dot(&w, &w).sqrt();
                col.h[j + 1][j] = hnext;
                for i in 0..j {
                    let t = col.cs[i] * col.h[i][j] + col.sn[i] * col.h[i + 1][j];
                    col.h[i + 1][j] = -col.sn[i] * col.h[i][j] + col.cs[i] * col.h[i + 1][j];
                    col.h[i][j] = t;
                }
                let d = col.h[j][j].hypot(col.h[j + 1][j]);
                if d == 0.0 || !d.is_finite() {
                    return Err(SolveError::NonFiniteSolution);
                }
                col.cs[j] = col.h[j][j] / d;
                col.sn[j] = col.h[j + 1][j] / d;
                col.h[j][j] = d;
                col.h[j + 1][j] = 0.0;
                col.g[j + 1] = -col.sn[j] * col.g[j];
                col.g[j] *= col.cs[j];
                col.cols = j + 1;
                col.steps += 1;
                if col.g[j + 1].abs() <= col.target || hnext == 0.0 || col.steps >= max_iter || col.cols == restart {
                    col.open = false;
                } else {
                    col.v.push(w.iter().map(|wk| wk / hnext).collect());
                }
            }
        }
        // the cycle's correction, x += M⁻¹·(V·y) with y = H⁻¹·g (upper triangular)
        let active: Vec<usize> = (0..k).filter(|&c| !cols[c].converged).collect();
        let mut stacked = vec![0.0; n * active.len()];
        for (ai, &c) in active.iter().enumerate() {
            let col = &cols[c];
            let mut y = vec![0.0f64; col.cols];
            for i in (0..col.cols).rev() {
                let s: f64 = (i + 1..col.cols).map(|q| col.h[i][q] * y[q]).sum();
                y[i] = (col.g[i] - s) / col.h[i][i];
            }
            let out = &mut stacked[ai * n..(ai + 1) * n];
            for (vi, &yi) in col.v.iter().zip(&y) {
                for (o, vk) in out.iter_mut().zip(vi) {
                    *o += yi * vk;
                }
            }
        }
        let dx = m.solve_columns(&stacked, active.len())?;
        for (ai, &c) in active.iter().enumerate() {
            for (xi, di) in cols[c].x.iter_mut().zip(&dx[ai * n..(ai + 1) * n]) {
                *xi += di;
            }
            cols[c].v = Vec::new();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spd_small() {
        // [[4,1],[1,3]] x = [1,2] → x = [1/11, 7/11]
        let s = SpdSolver::new(2, &[(0, 0, 4.0), (1, 0, 1.0), (0, 1, 1.0), (1, 1, 3.0)]).unwrap();
        let x = s.solve_columns(&[1.0, 2.0], 1).unwrap();
        assert!((x[0] - 1.0 / 11.0).abs() < 1e-14 && (x[1] - 7.0 / 11.0).abs() < 1e-14);
    }

    #[test]
    fn spd_rejects_semidefinite() {
        let e = SpdSolver::new(2, &[(0, 0, 1.0), (1, 0, -1.0), (1, 1, 1.0)]).unwrap_err();
        assert!(matches!(e, SolveError::NotPositiveDefinite { .. } | SolveError::NonFiniteSolution));
    }

    /// Duplicates are summed in input order, columns come out sorted by row, and with
    /// `lower_only` the upper triangle is dropped: checked entry by entry against a dense sum of
    /// the same triplets, given in a scrambled order.
    #[test]
    fn build_matrix_sums_duplicates_into_sorted_columns() {
        let n = 5;
        let mut triplets = Vec::new();
        for t in 0..60usize {
            // all 25 entries, 2–3 times each, every column's rows arriving out of order
            let (row, col) = ((3 * t + t / n) % n, (2 * t + 1) % n);
            triplets.push((row, col, 0.1 * t as f64 - 2.0));
        }
        for lower_only in [false, true] {
            let m = build_matrix(n, &triplets, lower_only).unwrap();
            let mut dense = vec![vec![0.0f64; n]; n];
            for &(r, c, v) in &triplets {
                if !(lower_only && r < c) {
                    dense[r][c] += v;
                }
            }
            let (ptr, rows, vals) = (m.symbolic().col_ptr(), m.symbolic().row_idx(), m.val());
            let mut seen = vec![vec![false; n]; n];
            for c in 0..n {
                let col_rows = &rows[ptr[c]..ptr[c + 1]];
                assert!(col_rows.windows(2).all(|w| w[0] < w[1]), "column {c} not sorted: {col_rows:?}");
                for (i, &r) in col_rows.iter().enumerate() {
                    assert_eq!(vals[ptr[c] + i], dense[r][c], "entry ({r}, {c})");
                    seen[r][c] = true;
                }
            }
            for (r, row) in seen.iter().enumerate() {
                for (c, &was_seen) in row.iter().enumerate() {
                    let expected = triplets.iter().any(|&(a, b, _)| a == r && b == c) && !(lower_only && r < c);
                    assert_eq!(was_seen, expected, "pattern at ({r}, {c})");
                }
            }
        }
    }

    /// A column longer than the linear-search limit (a high-valence vertex) switches to a row
    /// map mid-assembly and still sums every entry in input order; the first invalid
    /// contribution is the error, whatever follows it.
    #[test]
    fn assembly_sums_long_columns_and_reports_the_first_bad_entry() {
        let n = 120;
        let mut triplets = Vec::new();
        for t in 0..900usize {
            // column 3 receives 100 distinct rows, each several times, out of order
            let row = (37 * t + 11) % 100 + 20;
            triplets.push((row, 3, (t as f64).sin()));
            triplets.push((t % n, t % n, 1.0 + 0.25 * t as f64));
        }
        let m = build_matrix(n, &triplets, true).unwrap();
        let mut dense = vec![vec![0.0f64; n]; n];
        for &(r, c, v) in &triplets {
            dense[r][c] += v;
        }
        let (ptr, rows, vals) = (m.symbolic().col_ptr(), m.symbolic().row_idx(), m.val());
        assert_eq!(ptr[4] - ptr[3], 101, "column 3: 100 rows below the diagonal and the diagonal");
        for c in 0..n {
            let col_rows = &rows[ptr[c]..ptr[c + 1]];
            assert!(col_rows.windows(2).all(|w| w[0] < w[1]), "column {c} not sorted");
            for (i, &r) in col_rows.iter().enumerate() {
                assert_eq!(vals[ptr[c] + i], dense[r][c], "entry ({r}, {c})");
            }
        }
        let mut a = Assembly::new(4, true);
        a.add(0, 0, 1.0);
        a.add(1, 3, f64::NAN); // above the diagonal, still checked
        a.add(7, 0, 1.0);
        assert_eq!(SpdSolver::factor(a).unwrap_err(), SolveError::NonFiniteEntry { row: 1, col: 3 });
        let mut a = Assembly::new(4, true);
        a.add(9, 0, 1.0);
        a.add(0, 0, f64::INFINITY);
        assert_eq!(
            SpdSolver::factor(a).unwrap_err(),
            SolveError::IndexOutOfRange { row: 9, col: 0, n: 4 }
        );
    }

    /// GMRES preconditioned with the symmetric part's Cholesky factor solves a non-symmetric,
    /// diagonally dominant system (two right-hand sides) to the LU's answer; with too few steps
    /// allowed it says so instead of returning an unconverged answer.
    #[test]
    fn gmres_matches_the_lu_on_a_non_symmetric_system() {
        let n = 200;
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut trip = Vec::new();
        let mut sym = Assembly::new(n, true);
        for i in 0..n {
            let mut off = 0.0;
            for d in [1usize, 2, 7] {
                let j = (i + d) % n;
                let (wij, wji) = (0.2 + rnd(), 0.2 + rnd());
                trip.push((i, j, -wij));
                trip.push((j, i, -wji));
                sym.add(i, j, -0.5 * (wij + wji));
                sym.add(j, i, -0.5 * (wij + wji));
                off += wij;
            }
            trip.push((i, i, 3.0 + 2.0 * off));
            sym.add(i, i, 3.0 + 2.0 * off);
        }
        let b: Vec<f64> = (0..2 * n).map(|_| rnd() - 0.5).collect();
        let a = SparseMatrix::new(n, &trip).unwrap();
        let pre = SpdSolver::factor(sym).unwrap();
        let GmresSolution { x, steps } = gmres_solve_columns(&a, &pre, &b, 2, 1e-14, 10, 200).unwrap().expect("converges");
        let lu = lu_solve(n, &trip, &b, 2).unwrap();
        let worst = x.iter().zip(&lu).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-12, "GMRES and LU differ by {worst:e} after {steps:?} steps");
        assert!(steps.iter().all(|&k| k > 1), "{steps:?}");
        assert_eq!(gmres_solve_columns(&a, &pre, &b, 2, 1e-14, 10, 1).unwrap(), None);
    }

    #[test]
    fn empty_system() {
        let s = SpdSolver::new(0, &[]).unwrap();
        assert!(s.solve(&[]).unwrap().is_empty());
        assert!(lu_solve(0, &[], &[], 2).unwrap().is_empty());
    }
}
