//! Geometry operators, sparse solvers and parameterization over [`crate::mesh`] data.
