//! Shared by the fuzz targets: read the input as `format` (known size and streaming), and
//! when it reads, check that write → read → write is byte-identical.

use meshmend::mesh::Mesh;
use meshmend::mesh::io::{self, Format, MeshIoError, ReadLimits, WriteOptions};

pub fn check(data: &[u8], format: Format) {
    // Small limits keep each run fast; the limit checks themselves are exercised too.
    let limits = ReadLimits { max_vertices: 200_000, max_faces: 400_000 };
    let sized = io::read_bytes(data, Some(format), &limits);
    let streamed = io::read_from(data, Some(format), &limits);
    let _ = io::read_bytes(data, None, &limits);
    match (&sized, &streamed) {
        (Ok(a), Ok(b)) => assert!(same(a, b), "sized and streamed reads differ"),
        // The sized reader may refuse earlier (header counts against the file size).
        (Err(_), _) | (_, Err(_)) => {}
    }
    let Ok(mesh) = sized else { return };
    for binary in [true, false] {
        let opts = WriteOptions { binary };
        let first = match io::write_bytes(&mesh, format, &opts) {
            Ok(b) => b,
            // e.g. an ascii STL coordinate beyond f32 range cannot go to binary STL.
            Err(MeshIoError::Unwritable { .. }) if format == Format::Stl && binary => continue,
            Err(e) => panic!("a mesh we read must be writable: {e}"),
        };
        let back = io::read_bytes(&first, Some(format), &limits).expect("our own output must read");
        let second = io::write_bytes(&back, format, &opts).expect("second write");
        assert!(first == second, "write → read → write differs ({format}, binary={binary})");
    }
}

/// Bitwise equality (`Mesh`'s `PartialEq` says NaN != NaN, and NaN is a legal property value).
fn same(a: &Mesh, b: &Mesh) -> bool {
    let bits = |m: &Mesh| m.positions.iter().flat_map(|p| p.iter().map(|c| c.to_bits())).collect::<Vec<_>>();
    bits(a) == bits(b)
        && a.faces == b.faces
        && a.vertex_props.len() == b.vertex_props.len()
        && a.vertex_props.iter().zip(&b.vertex_props).all(|(p, q)| {
            p.name == q.name && p.kind == q.kind && p.values.iter().map(|v| v.to_bits()).eq(q.values.iter().map(|v| v.to_bits()))
        })
}
