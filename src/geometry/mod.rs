//! Geometry operators, sparse solvers and parameterization over [`crate::mesh`] data.
//!
//! Plain functions over plain data (`positions: &[Vec3]` plus a [`crate::mesh::topology::Topology`],
//! typically of a local sub-mesh the caller built):
//!
//! - [`autocorrelation`]: radial autocorrelation of a field on surface points (the pattern
//!   scale, §2.7);
//! - [`laplacian`]: cotangent weights, vertex areas, Laplacian coordinates, the Dirichlet system
//!   of the inverse Laplacian (DESIGN §2.5, §2.8);
//! - [`sparse`]: sparse Cholesky / LU wrappers over faer;
//! - [`frames`]: vertex normals, tangent frames (B, N, T), parameterization Jacobians (§2.6, §2.7);
//! - [`geodesic`]: multi-source Dijkstra (§2.2);
//! - [`parameterize`]: mean-value map of a disk onto the unit square (§2.6).

pub mod autocorrelation;
pub mod frames;
pub mod geodesic;
pub mod laplacian;
pub mod parameterize;
pub mod sparse;

pub use frames::{
    jacobian_in_frame, jacobian_world_to_uv, tangent_frames, tangent_frames_with_normals, vertex_normals, vertex_uv_gradients,
};
pub use geodesic::{dijkstra, dijkstra_reached};
pub use laplacian::{
    COT_MAX, DirichletSystem, cotan_dirichlet_system, cotan_matrix_lower, cotan_weights, laplacian_coordinates,
    laplacian_coordinates_guarded, uniform_laplacian_coordinates, vertex_areas,
};
pub use parameterize::{
    ParamError, ParamStats, flipped_triangles, mean_value_unit_square, mean_value_unit_square_with_stats, uv_triangle_orientations,
};
pub use sparse::{Assembly, LuSolver, SolveError, SpdSolver, lu_solve};
