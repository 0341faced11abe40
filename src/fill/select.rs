//! Which boundary loops to fill (DESIGN §2.1, parameter `holes`).

use super::params::HoleSelection;
use crate::mesh::Vec3;
use crate::mesh::holes::BoundaryLoop;

/// Indices (into `loops`) of the loops to fill, ascending, or a message saying why the
/// selection names no valid loop. `auto` and `max_boundary_edges` never select outer loops;
/// `loops` and `near` are explicit requests and may (the caller reports it).
pub fn select_holes(loops: &[BoundaryLoop], selection: &HoleSelection, positions: &[Vec3]) -> Result<Vec<usize>, String> {
    let mut chosen: Vec<usize> = match selection {
        HoleSelection::Auto => (0..loops.len()).filter(|&i| !loops[i].outer).collect(),
        HoleSelection::MaxBoundaryEdges(n) => (0..loops.len())
            .filter(|&i| !loops[i].outer && loops[i].boundary_edges <= *n)
            .collect(),
        HoleSelection::Loops(list) => {
            for &i in list {
                if i >= loops.len() {
                    return Err(format!(
                        "loop index {i} does not exist: the mesh has {} boundary loop(s)",
                        loops.len()
                    ));
                }
            }
            list.clone()
        }
        HoleSelection::Near(points) => {
            if loops.is_empty() {
                return Err("the mesh has no boundary loop".into());
            }
            points
                .iter()
                .map(|p| {
                    let p = Vec3::new(p[0], p[1], p[2]);
                    let dist = |l: &BoundaryLoop| {
                        l.vertices
                            .iter()
                            .map(|&v| (positions[v as usize] - p).norm_squared())
                            .fold(f64::INFINITY, f64::min)
                    };
                    // Nearest loop by its closest vertex; ties go to the lower index.
                    let mut best = (f64::INFINITY, 0usize);
                    for (i, l) in loops.iter().enumerate() {
                        let d = dist(l);
                        if d < best.0 {
                            best = (d, i);
                        }
                    }
                    best.1
                })
                .collect()
        }
    };
    chosen.sort_unstable();
    chosen.dedup();
    Ok(chosen)
}
