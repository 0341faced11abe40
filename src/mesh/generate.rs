//! Analytic test surfaces: triangulated lattices, spheres, cylinders, and holes cut into them.
//! Used by the tests and benchmarks so they need no external data.

use std::collections::HashMap;

use super::{Mesh, Vec3};

/// A near-equilateral triangular lattice in the plane z = 0 covering `[0, width] × [0,
/// height]` with edge length `edge`, faces counter-clockwise seen from +z.
pub fn triangular_lattice(width: f64, height: f64, edge: f64) -> Mesh {
    let row_h = edge * 3f64.sqrt() / 2.0;
    let nx = (width / edge).round().max(1.0) as usize;
    let ny = (height / row_h).round().max(1.0) as usize;
    let mut positions = Vec::with_capacity((nx + 1) * (ny + 1));
    for j in 0..=ny {
        let shift = if j % 2 == 1 { 0.5 * edge } else { 0.0 };
        for i in 0..=nx {
            positions.push(Vec3::new(i as f64 * edge + shift, j as f64 * row_h, 0.0));
        }
    }
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut faces = Vec::with_capacity(2 * nx * ny);
    for j in 0..ny {
        for i in 0..nx {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i, j + 1), id(i + 1, j + 1));
            if j % 2 == 0 {
                faces.push([a, b, c]);
                faces.push([b, d, c]);
            } else {
                faces.push([a, d, c]);
                faces.push([a, b, d]);
            }
        }
    }
    Mesh::new(positions, faces)
}

/// A rectangular grid `nx × ny` cells of size `step`, split along one diagonal.
pub fn square_grid(nx: usize, ny: usize, step: f64) -> Mesh {
    let mut positions = Vec::new();
    for j in 0..=ny {
        for i in 0..=nx {
            positions.push(Vec3::new(i as f64 * step, j as f64 * step, 0.0));
        }
    }
    let id = |i: usize, j: usize| (j * (nx + 1) + i) as u32;
    let mut faces = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            faces.push([id(i, j), id(i + 1, j), id(i + 1, j + 1)]);
            faces.push([id(i, j), id(i + 1, j + 1), id(i, j + 1)]);
        }
    }
    Mesh::new(positions, faces)
}

/// An icosphere of the given radius centred at the origin, `subdivisions` times refined,
/// outward-facing.
pub fn icosphere(radius: f64, subdivisions: usize) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let mut positions: Vec<Vec3> = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut faces: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..subdivisions {
        let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
        let mut midpoint = |a: u32, b: u32, positions: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                positions.push(((positions[a as usize] + positions[b as usize]) * 0.5).normalize());
                (positions.len() - 1) as u32
            })
        };
        let mut next = Vec::with_capacity(faces.len() * 4);
        for &[a, b, c] in &faces {
            let ab = midpoint(a, b, &mut positions);
            let bc = midpoint(b, c, &mut positions);
            let ca = midpoint(c, a, &mut positions);
            next.extend_from_slice(&[[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]);
        }
        faces = next;
    }
    for p in &mut positions {
        *p *= radius;
    }
    Mesh::new(positions, faces)
}

/// Removes every face with a vertex closer than `radius` to `center` and drops the vertices
/// no face uses any more, keeping the order of the rest (like the public cases' inputs).
pub fn cut_hole(mesh: &Mesh, center: Vec3, radius: f64) -> Mesh {
    cut_where(mesh, |p| (p - center).norm() < radius)
}

/// Removes every face with a vertex for which `inside` holds; drops unused vertices.
pub fn cut_where(mesh: &Mesh, inside: impl Fn(Vec3) -> bool) -> Mesh {
    let gone: Vec<bool> = mesh.positions.iter().map(|&p| inside(p)).collect();
    let faces: Vec<[u32; 3]> = mesh
        .faces
        .iter()
        .copied()
        .filter(|f| f.iter().all(|&v| !gone[v as usize]))
        .collect();
    compact(mesh, faces)
}

/// Keeps only vertices used by `faces`, in their original order, renumbering faces.
pub fn compact(mesh: &Mesh, faces: Vec<[u32; 3]>) -> Mesh {
    let mut used = vec![false; mesh.positions.len()];
    for f in &faces {
        for &v in f {
            used[v as usize] = true;
        }
    }
    let mut new_index = vec![u32::MAX; mesh.positions.len()];
    let mut positions = Vec::new();
    for (i, &u) in used.iter().enumerate() {
        if u {
            new_index[i] = positions.len() as u32;
            positions.push(mesh.positions[i]);
        }
    }
    let vertex_props = mesh
        .vertex_props
        .iter()
        .map(|p| super::VertexProperty {
            name: p.name.clone(),
            kind: p.kind,
            values: p.values.iter().zip(&used).filter(|(_, u)| **u).map(|(v, _)| *v).collect(),
        })
        .collect();
    let faces = faces.into_iter().map(|f| f.map(|v| new_index[v as usize])).collect();
    Mesh {
        positions,
        faces,
        vertex_props,
        coordinates: mesh.coordinates,
    }
}

/// A height field of `count` Gaussian bumps and dents (unit height, sign alternating at
/// random) at random places in `[0, extent]²`, of widths in `[min_width, max_width]`: relief
/// at many scales with no common period, as a scan's surroundings have. The places come from
/// a fixed linear congruential sequence seeded with `seed`, so the field is reproducible.
pub fn scattered_bumps(seed: u64, count: usize, extent: f64, min_width: f64, max_width: f64) -> impl Fn(f64, f64) -> f64 {
    let mut state = seed;
    let mut next = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let bumps: Vec<(f64, f64, f64, f64)> = (0..count)
        .map(|_| {
            let (x, y, w) = (extent * next(), extent * next(), min_width + (max_width - min_width) * next());
            (x, y, w, if next() < 0.5 { -1.0 } else { 1.0 })
        })
        .collect();
    move |x, y| {
        bumps
            .iter()
            .map(|&(cx, cy, w, a)| a * (-((x - cx).powi(2) + (y - cy).powi(2)) / (w * w)).exp())
            .sum()
    }
}
