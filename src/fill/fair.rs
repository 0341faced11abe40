//! Fairing of a hole patch (DESIGN §2.4 step 3): the new vertices solve Δ²x = 0 with the loop
//! and the ring of original vertices around it fixed, which makes the patch meet the surface
//! with tangent continuity. One sparse SPD solve (three right-hand sides).
//!
//! Discretization: minimize `Σ_k |(Lc·x)_k|² / A_k` over the free positions, where `Lc` is the
//! symmetric cotangent matrix and `A_k` the barycentric area, for every vertex `k` that is free
//! or adjacent to a free vertex. Its normal equations `(Lcᵀ A⁻¹ Lc)[I,I] x_I = −(Lcᵀ A⁻¹ Lc)[I,F] x_F`
//! are the discrete bi-Laplace equation, symmetric positive definite once the loop is fixed.

use crate::geometry::laplacian::{cotan_weights, vertex_areas};
use crate::geometry::sparse::{Assembly, SpdSolver};
use crate::mesh::Vec3;
use crate::mesh::topology::Topology;

#[derive(Debug, thiserror::Error)]
pub enum FairError {
    #[error("fairing system: {0}")]
    Solve(String),
    #[error("canceled")]
    Canceled,
    /// The hole's patch cannot be built (a triangulation or a check of it failed).
    #[error("{0}")]
    Patch(String),
    #[error("fairing patch topology: {0}")]
    Topology(#[from] crate::mesh::topology::TopologyError),
}

/// Moves the vertices with `free[v]` to the fair surface spanned by the others.
/// `positions` are local to the patch mesh `faces` (which must include every face incident to
/// a vertex adjacent to a free vertex, so that those Laplacians are complete).
/// Returns the number of degenerate triangles the cotangent weights had to guard.
pub fn fair_patch(positions: &mut [Vec3], faces: &[[u32; 3]], free: &[bool]) -> Result<usize, FairError> {
    fair_with_data(positions, faces, free, 0.0)
}

/// Bi-Laplacian smoothing with a data term: minimizes
/// `Σ_k |(Lc·x)_k|² / A_k + data_weight · Σ_{i free} A_i·|x_i − x⁰_i|²`. With `data_weight = 1/t`
/// it damps a wave of wavenumber κ by `1 / (1 + t·κ⁴)`: a much sharper low-pass than the
/// Laplacian step `1 / (1 + t·κ²)`, which keeps a curved base (a sphere's curvature barely
/// moves) while removing relief at the pattern scale. `data_weight = 0` is [`fair_patch`].
/// Energy rows are taken only at vertices interior to the patch mesh (a boundary vertex's
/// one-sided Laplacian would pull the surface inward).
pub fn fair_with_data(positions: &mut [Vec3], faces: &[[u32; 3]], free: &[bool], data_weight: f64) -> Result<usize, FairError> {
    fair_with_data_weights(positions, faces, free, &vec![data_weight; positions.len()])
}

/// [`fair_with_data`] with a data weight per vertex: a free vertex with weight `0` is purely
/// fair (it follows the smooth continuation of its surroundings), one with `1/t` is low-passed.
pub fn fair_with_data_weights(positions: &mut [Vec3], faces: &[[u32; 3]], free: &[bool], data_weights: &[f64]) -> Result<usize, FairError> {
    let topo = Topology::build(positions.len(), faces)?;
    let (hw, guarded) = cotan_weights(positions, &topo);
    let areas = vertex_areas(positions, &topo);
    let n = positions.len();
    let (free_index, nfree) = free_indices(free);
    if nfree == 0 {
        return Ok(guarded);
    }
    // Rows of Lc for the vertices whose Laplacian enters the energy.
    let in_energy = free_or_adjacent(free, &topo);
    let mean_area = areas.iter().sum::<f64>() / n as f64;
    let mut matrix = Assembly::new(nfree, true);
    let mut rhs = vec![Vec3::zeros(); nfree];
    let mut row: Vec<(u32, f64)> = Vec::with_capacity(16);
    for k in 0..n as u32 {
        if !in_energy[k as usize] || topo.is_boundary_vertex(k) {
            continue;
        }
        row.clear();
        let mut diag = 0.0;
        row.push((k, 0.0));
        for h in topo.outgoing(k) {
            let j = topo.to(h);
            let o = topo.opposite(h);
            let w = hw[h as usize] + if o == crate::mesh::topology::NONE { 0.0 } else { hw[o as usize] };
            row.push((j, -w));
            diag += w;
        }
        if topo.is_boundary_vertex(k) {
            // the last spoke of a boundary fan (incoming boundary edge) has no outgoing h
            let last = topo.outgoing(k).last().expect("boundary vertex has faces");
            let j = topo.from(topo.prev(last));
            let w = hw[topo.prev(last) as usize];
            row.push((j, -w));
            diag += w;
        }
        row[0].1 = diag;
        let inv_a = 1.0 / areas[k as usize].max(1e-12 * mean_area).max(f64::MIN_POSITIVE);
        push_energy_row(&row, inv_a, positions, &free_index, &mut matrix, &mut rhs);
    }
    for v in 0..n {
        let fi = free_index[v];
        if fi != u32::MAX && data_weights[v] > 0.0 {
            let w = data_weights[v] * areas[v].max(1e-12 * mean_area);
            matrix.add(fi as usize, fi as usize, w);
            rhs[fi as usize] += positions[v] * w;
        }
    }
    solve_free(positions, &free_index, matrix, &rhs)?;
    Ok(guarded)
}

/// Curvature-continuous fairing (the tri-Laplacian Δ³x = 0, CGAL's `fairing_continuity = 2`):
/// moves the vertices with `free[v]` to minimize the Dirichlet energy of the Laplacian,
/// `Σ_(i,j) w_ij·|y_i − y_j|²` with `y = A⁻¹·Lc·x` over the edges whose two ends have complete
/// rings (negative cotangent weights clamped to 0), whose normal equations are the discrete
/// Δ³x = 0 at the free vertices: the patch continues the surroundings' curvature as well as
/// their tangent plane. Needs two fixed rings around the free vertices (and their faces).
/// Returns the number of guarded degenerate triangles.
pub fn fair_patch_curvature(positions: &mut [Vec3], faces: &[[u32; 3]], free: &[bool]) -> Result<usize, FairError> {
    let topo = Topology::build(positions.len(), faces)?;
    let (hw, guarded) = cotan_weights(positions, &topo);
    let areas = vertex_areas(positions, &topo);
    let n = positions.len();
    let mean_area = areas.iter().sum::<f64>() / n.max(1) as f64;
    let inv_area = |k: usize| 1.0 / areas[k].max(1e-12 * mean_area).max(f64::MIN_POSITIVE);
    let (free_index, nfree) = free_indices(free);
    if nfree == 0 {
        return Ok(guarded);
    }
    let edge_weight = |h: u32| {
        let o = topo.opposite(h);
        hw[h as usize] + if o == crate::mesh::topology::NONE { 0.0 } else { hw[o as usize] }
    };
    // y_k = (Lc·x)_k / A_k as a row over x, for interior vertices
    let y_row = |k: u32| -> Vec<(u32, f64)> {
        let ia = inv_area(k as usize);
        let mut row = vec![(k, 0.0)];
        for h in topo.outgoing(k) {
            let w = edge_weight(h);
            row.push((topo.to(h), -w * ia));
            row[0].1 += w * ia;
        }
        row
    };
    // vertices whose y involves a free vertex
    let near = free_or_adjacent(free, &topo);
    let mut acc: Vec<f64> = vec![0.0; n];
    let mut listed = vec![false; n];
    let mut touched: Vec<u32> = Vec::new();
    let mut matrix = Assembly::new(nfree, true);
    let mut rhs = vec![Vec3::zeros(); nfree];
    for i in 0..n as u32 {
        if topo.is_boundary_vertex(i) {
            continue;
        }
        for h in topo.outgoing(i) {
            let j = topo.to(h);
            // each edge once, both ends interior, one of them touching a free vertex
            if j < i || topo.is_boundary_vertex(j) || !(near[i as usize] || near[j as usize]) {
                continue;
            }
            let w = edge_weight(h).max(0.0);
            if w == 0.0 {
                continue;
            }
            for (r, sign) in [(y_row(i), 1.0), (y_row(j), -1.0)] {
                for (v, c) in r {
                    if !listed[v as usize] {
                        listed[v as usize] = true;
                        touched.push(v);
                    }
                    acc[v as usize] += sign * c;
                }
            }
            touched.sort_unstable();
            let row: Vec<(u32, f64)> = touched.iter().map(|&v| (v, acc[v as usize])).collect();
            for &v in &touched {
                acc[v as usize] = 0.0;
                listed[v as usize] = false;
            }
            touched.clear();
            push_energy_row(&row, w, positions, &free_index, &mut matrix, &mut rhs);
        }
    }
    solve_free(positions, &free_index, matrix, &rhs)?;
    Ok(guarded)
}

/// Marks the free vertices and their neighbours.
fn free_or_adjacent(free: &[bool], topo: &Topology) -> Vec<bool> {
    let mut mark = free.to_vec();
    for v in 0..free.len() as u32 {
        if free[v as usize] {
            for u in topo.neighbors(v) {
                mark[u as usize] = true;
            }
        }
    }
    mark
}

/// Each free vertex's index among the free ones (`u32::MAX` for a fixed vertex), and their
/// count.
fn free_indices(free: &[bool]) -> (Vec<u32>, usize) {
    let mut free_index = vec![u32::MAX; free.len()];
    let mut nfree = 0usize;
    for (v, &f) in free.iter().enumerate() {
        if f {
            free_index[v] = nfree as u32;
            nfree += 1;
        }
    }
    (free_index, nfree)
}

/// Adds the energy term `w·|Σ_j row_j·x_j|²` to the normal equations over the free vertices
/// (lower triangle of `matrix`, right-hand side `rhs`): the fixed vertices'
/// part of the row moves to the right-hand side.
fn push_energy_row(row: &[(u32, f64)], w: f64, positions: &[Vec3], free_index: &[u32], matrix: &mut Assembly, rhs: &mut [Vec3]) {
    let mut fixed = Vec3::zeros();
    for &(j, c) in row {
        if free_index[j as usize] == u32::MAX {
            fixed += positions[j as usize] * c;
        }
    }
    for &(i, ci) in row {
        let fi = free_index[i as usize];
        if fi == u32::MAX {
            continue;
        }
        rhs[fi as usize] -= fixed * (ci * w);
        for &(j, cj) in row {
            let fj = free_index[j as usize];
            if fj != u32::MAX && fj <= fi {
                matrix.add(fi as usize, fj as usize, ci * cj * w);
            }
        }
    }
}

/// Solves the normal equations and writes the free vertices' positions.
fn solve_free(positions: &mut [Vec3], free_index: &[u32], matrix: Assembly, rhs: &[Vec3]) -> Result<(), FairError> {
    let solver = SpdSolver::factor(matrix).map_err(|e| FairError::Solve(e.to_string()))?;
    let x = solver.solve(rhs).map_err(|e| FairError::Solve(e.to_string()))?;
    for (p, &fi) in positions.iter_mut().zip(free_index) {
        if fi != u32::MAX {
            *p = x[fi as usize];
        }
    }
    Ok(())
}
