//! Mesh data: indexed triangles with f64 positions and per-vertex extra properties, plus
//! I/O ([`io`]), half-edge topology ([`topology`]) and boundary loops ([`holes`]).

pub mod generate;
pub mod holes;
pub mod io;
pub mod topology;
pub mod validate;

pub use nalgebra::Vector3;

/// A 3D point or vector in f64.
pub type Vec3 = Vector3<f64>;

/// Scalar type a per-vertex property was stored with, so a writer can give it back unchanged.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScalarKind {
    I8,
    U8,
    I16,
    U16,
    I32,
    U32,
    F32,
    F64,
}

impl ScalarKind {
    /// Whether values of this kind are integers (interpolated values get rounded and clamped).
    pub fn is_integer(self) -> bool {
        !matches!(self, ScalarKind::F32 | ScalarKind::F64)
    }

    /// Round and clamp `v` into the range of this kind (identity for floats but f32 rounding).
    pub fn coerce(self, v: f64) -> f64 {
        let (lo, hi) = match self {
            ScalarKind::I8 => (i8::MIN as f64, i8::MAX as f64),
            ScalarKind::U8 => (0.0, u8::MAX as f64),
            ScalarKind::I16 => (i16::MIN as f64, i16::MAX as f64),
            ScalarKind::U16 => (0.0, u16::MAX as f64),
            ScalarKind::I32 => (i32::MIN as f64, i32::MAX as f64),
            ScalarKind::U32 => (0.0, u32::MAX as f64),
            ScalarKind::F32 => return v as f32 as f64,
            ScalarKind::F64 => return v,
        };
        if v.is_nan() { lo.max(0.0) } else { v.round().clamp(lo, hi) }
    }
}

/// One extra per-vertex property (colour channel, normal component, confidence, texture
/// coordinate, …). Values are held as f64, which represents every PLY scalar type exactly.
#[derive(Clone, Debug, PartialEq)]
pub struct VertexProperty {
    pub name: String,
    pub kind: ScalarKind,
    /// One value per vertex, in vertex order.
    pub values: Vec<f64>,
}

/// An indexed triangle mesh. Faces are counter-clockwise seen from outside (consistent
/// orientation is checked by [`topology::Topology::build`]).
#[derive(Clone, Debug, Default)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub faces: Vec<[u32; 3]>,
    /// Extra per-vertex properties, each with `positions.len()` values.
    pub vertex_props: Vec<VertexProperty>,
    /// The scalar type the file stored the coordinates as, when it said (PLY `float` or
    /// `double`, binary STL's f32; `None` for text formats and meshes built in memory), so a
    /// writer can give a `float` scan back as `float` even after vertices were added.
    pub coordinates: Option<ScalarKind>,
}

/// Meshes are equal when their geometry and properties are: how a file stored the coordinates
/// is a hint for writers, not part of the mesh.
impl PartialEq for Mesh {
    fn eq(&self, other: &Mesh) -> bool {
        self.positions == other.positions && self.faces == other.faces && self.vertex_props == other.vertex_props
    }
}

impl Mesh {
    pub fn new(positions: Vec<Vec3>, faces: Vec<[u32; 3]>) -> Self {
        Mesh {
            positions,
            faces,
            vertex_props: Vec::new(),
            coordinates: None,
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.positions.len()
    }

    pub fn face_count(&self) -> usize {
        self.faces.len()
    }

    /// The three corner positions of face `f`.
    pub fn triangle(&self, f: usize) -> [Vec3; 3] {
        let [a, b, c] = self.faces[f];
        [self.positions[a as usize], self.positions[b as usize], self.positions[c as usize]]
    }

    /// Area-weighted (unnormalized: twice the area) normal of face `f`.
    pub fn face_normal_scaled(&self, f: usize) -> Vec3 {
        let [a, b, c] = self.triangle(f);
        (b - a).cross(&(c - a))
    }

    /// A copy of `mesh` whose vertex, property and face storage has room for `extra_vertices`
    /// and `extra_faces` more.
    pub fn with_capacity_from(mesh: &Mesh, extra_vertices: usize, extra_faces: usize) -> Mesh {
        let mut positions = Vec::with_capacity(mesh.positions.len() + extra_vertices);
        positions.extend_from_slice(&mesh.positions);
        let mut faces = Vec::with_capacity(mesh.faces.len() + extra_faces);
        faces.extend_from_slice(&mesh.faces);
        let vertex_props = mesh
            .vertex_props
            .iter()
            .map(|p| {
                let mut values = Vec::with_capacity(p.values.len() + extra_vertices);
                values.extend_from_slice(&p.values);
                VertexProperty {
                    name: p.name.clone(),
                    kind: p.kind,
                    values,
                }
            })
            .collect();
        Mesh {
            positions,
            faces,
            vertex_props,
            coordinates: mesh.coordinates,
        }
    }

    /// Total surface area.
    pub fn area(&self) -> f64 {
        (0..self.faces.len()).map(|f| 0.5 * self.face_normal_scaled(f).norm()).sum()
    }

    /// Mean length of all face edges (each interior edge counted twice; fine as a scale).
    pub fn mean_edge_length(&self) -> f64 {
        if self.faces.is_empty() {
            return 0.0;
        }
        let mut sum = 0.0;
        for f in &self.faces {
            for i in 0..3 {
                let a = self.positions[f[i] as usize];
                let b = self.positions[f[(i + 1) % 3] as usize];
                sum += (a - b).norm();
            }
        }
        sum / (3 * self.faces.len()) as f64
    }

    /// Axis-aligned bounding box `(min, max)`; `None` for an empty mesh.
    pub fn bounding_box(&self) -> Option<(Vec3, Vec3)> {
        let first = *self.positions.first()?;
        Some(self.positions.iter().fold((first, first), |(lo, hi), p| (lo.inf(p), hi.sup(p))))
    }

    /// Appends one vertex, extending every extra property with the given value source:
    /// `weights` are (existing vertex, weight) pairs whose weighted mean gives the value.
    pub fn push_interpolated_vertex(&mut self, p: Vec3, weights: &[(u32, f64)]) -> u32 {
        let idx = self.positions.len() as u32;
        self.positions.push(p);
        let wsum: f64 = weights.iter().map(|w| w.1).sum();
        for prop in &mut self.vertex_props {
            let v = if wsum > 0.0 {
                weights.iter().map(|&(i, w)| prop.values[i as usize] * w).sum::<f64>() / wsum
            } else {
                0.0
            };
            prop.values.push(prop.kind.coerce(v));
        }
        idx
    }
}
