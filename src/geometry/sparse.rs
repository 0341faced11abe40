//! Thin, typed wrappers over faer 0.24's sparse solvers: [`SpdSolver`] (sparse Cholesky,
//! `LLᵀ`) for the symmetric positive definite Dirichlet systems of DESIGN §2.8 and §2.4.3, and
//! [`lu_solve`] (sparse LU with partial pivoting) for the non-symmetric mean-value system of
//! DESIGN §2.6.
//!
//! Matrices are given as `(row, col, value)` triplets; duplicates are summed (faer's
//! `try_new_from_triplets` semantics), so assembly can simply push one triplet per half-edge.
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

/// Checks triplets against `n` and builds the faer matrix (duplicates summed, in input order).
/// With `lower_only`, entries strictly above the diagonal are dropped.
///
/// A counting sort by column into contiguous (row, value) pairs, then per column a sum of the
/// duplicates through a row → slot map and a sort of the distinct rows: the bi-Laplacian
/// systems arrive as ~30 duplicate-heavy triplets per row, and faer's generic constructor (an
/// index sort that reads the triplets indirectly) spent more time here than in the
/// factorization; a stable sort of each column's triplets by row still took 8 % of a relief
/// fill's instructions (callgrind, public voronoi case).
fn build_matrix(n: usize, triplets: &[(usize, usize, f64)], lower_only: bool) -> Result<SparseColMat<usize, f64>, SolveError> {
    let mut col_start = vec![0usize; n + 1];
    for &(row, col, val) in triplets {
        if row >= n || col >= n {
            return Err(SolveError::IndexOutOfRange { row, col, n });
        }
        if !val.is_finite() {
            return Err(SolveError::NonFiniteEntry { row, col });
        }
        if !(lower_only && row < col) {
            col_start[col + 1] += 1;
        }
    }
    for c in 0..n {
        col_start[c + 1] += col_start[c];
    }
    let mut next = col_start.clone();
    let mut pairs = vec![(0usize, 0.0f64); col_start[n]];
    for &(row, col, val) in triplets {
        if !(lower_only && row < col) {
            pairs[next[col]] = (row, val);
            next[col] += 1;
        }
    }
    let mut col_ptr = Vec::with_capacity(n + 1);
    let mut row_idx = Vec::with_capacity(pairs.len());
    let mut values = Vec::with_capacity(pairs.len());
    col_ptr.push(0usize);
    // Per column, duplicates are summed in input order through a row → slot map (the same
    // additions, in the same order, as a stable sort by row followed by a running sum), then
    // the column's distinct rows are sorted.
    let mut slot = vec![usize::MAX; n];
    let mut column: Vec<(usize, f64)> = Vec::new();
    for c in 0..n {
        column.clear();
        for &(row, val) in &pairs[col_start[c]..col_start[c + 1]] {
            match slot[row] {
                usize::MAX => {
                    slot[row] = column.len();
                    column.push((row, val));
                }
                at => column[at].1 += val,
            }
        }
        for &(row, _) in &column {
            slot[row] = usize::MAX;
        }
        // rows are distinct: an unstable sort gives the one order
        column.sort_unstable_by_key(|p| p.0);
        row_idx.extend(column.iter().map(|p| p.0));
        values.extend(column.iter().map(|p| p.1));
        col_ptr.push(row_idx.len());
    }
    let symbolic = SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
    Ok(SparseColMat::new(symbolic, values))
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
        let a = build_matrix(n, triplets, true)?;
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

    #[test]
    fn empty_system() {
        let s = SpdSolver::new(0, &[]).unwrap();
        assert!(s.solve(&[]).unwrap().is_empty());
        assert!(lu_solve(0, &[], &[], 2).unwrap().is_empty());
    }
}
