//! stub
use std::io::{Read, Write};
use super::input::Input;
use super::{MeshIoError, ReadLimits};
use crate::mesh::Mesh;
pub(crate) fn read<R: Read>(_input: &mut Input<R>, _limits: &ReadLimits) -> Result<Mesh, MeshIoError> { Err(MeshIoError::UnknownFormat) }
pub(crate) fn write<W: Write>(_m: &Mesh, _o: &mut W) -> Result<(), MeshIoError> { Err(MeshIoError::UnknownFormat) }
