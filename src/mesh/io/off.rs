//! OFF (Object File Format), plain `OFF` only.
//!
//! Read: an `OFF` line (counts may follow on the same line), `nv nf ne`, `nv` vertex lines
//! `x y z` and `nf` face lines `n i1 … in`; polygons are fan-triangulated. Values after the
//! coordinates or after the indices (per-vertex or per-face colours some writers append)
//! are ignored. `#` starts a comment; blank lines are skipped. Variants with a different
//! vertex layout (`COFF`, `NOFF`, `STOFF`, `4OFF`, `nOFF`, binary OFF) are refused with
//! [`MeshIoError::Unsupported`] rather than misread.
//!
//! Written: `OFF`, `nv nf 0`, coordinates in shortest round-trip text, triangles.
//! OFF has no named vertex properties, so extra properties are not written.

use std::io::{Read, Write};

use super::input::{Input, excerpt, token_str, tokens};
use super::{Format, Location, MeshIoError, ReadLimits, check_writable, prealloc, push_f64};
use crate::mesh::{Mesh, Vec3};

const F: Format = Format::Off;
const MAX_LINE: usize = 16 << 20;

/// The next line with content (comment stripped), with its number.
fn content_line<R: Read>(input: &mut Input<R>) -> Result<Option<(usize, &[u8])>, MeshIoError> {
    input.next_content_line(MAX_LINE, b'#')
}

fn parse_count(tok: Option<&[u8]>, what: &str, no: usize) -> Result<u64, MeshIoError> {
    let tok = tok.ok_or_else(|| MeshIoError::Header {
        format: F,
        line: Some(no),
        message: format!("missing {what} count"),
    })?;
    token_str(tok)
        .and_then(|s| s.parse::<u64>().ok())
        .ok_or_else(|| MeshIoError::Header {
            format: F,
            line: Some(no),
            message: format!("{what} count '{}' is not a non-negative integer", excerpt(tok)),
        })
}

pub(crate) fn read<R: Read>(input: &mut Input<R>, limits: &ReadLimits) -> Result<Mesh, MeshIoError> {
    let Some((no, line)) = content_line(input)? else {
        return Err(MeshIoError::Header {
            format: F,
            line: None,
            message: "no 'OFF' line".into(),
        });
    };
    let mut toks = tokens(line);
    let magic = toks.next().unwrap_or_default();
    if magic != b"OFF" {
        return Err(if magic.ends_with(b"OFF") {
            MeshIoError::Unsupported {
                format: F,
                message: format!("the '{}' variant (only plain OFF is read)", excerpt(magic)),
            }
        } else {
            MeshIoError::Header {
                format: F,
                line: Some(no),
                message: format!("expected 'OFF', found '{}'", excerpt(magic)),
            }
        });
    }
    let rest: Vec<Vec<u8>> = toks.map(|t| t.to_vec()).collect();
    if rest.first().is_some_and(|t| t.eq_ignore_ascii_case(b"BINARY")) {
        // `OFF BINARY` (Geomview's binary OFF) is a variant like the coloured ones, not a
        // counts line whose first value is not a number
        return Err(MeshIoError::Unsupported {
            format: F,
            message: "binary OFF (only plain text OFF is read)".into(),
        });
    }
    let (counts, cno): (Vec<Vec<u8>>, usize) = if rest.is_empty() {
        let Some((cno, line)) = content_line(input)? else {
            return Err(MeshIoError::Header {
                format: F,
                line: None,
                message: "no counts line".into(),
            });
        };
        (tokens(line).map(|t| t.to_vec()).collect(), cno)
    } else {
        (rest, no)
    };
    if counts.len() > 3 {
        return Err(MeshIoError::Header {
            format: F,
            line: Some(cno),
            message: "the counts line has more than 3 values".into(),
        });
    }
    let mut it = counts.iter().map(|v| v.as_slice());
    let nv = parse_count(it.next(), "vertex", cno)?;
    let nf = parse_count(it.next(), "face", cno)?;
    if nv > limits.max_vertices as u64 {
        return Err(MeshIoError::LimitExceeded {
            element: "vertex",
            declared: nv,
            limit: limits.max_vertices,
        });
    }
    if nf > limits.max_faces as u64 {
        return Err(MeshIoError::LimitExceeded {
            element: "face",
            declared: nf,
            limit: limits.max_faces,
        });
    }
    // "0 0 0\n" is the shortest vertex line, "3 0 0 0\n" the shortest face line.
    let mut positions = Vec::with_capacity(prealloc(input, nv, 6));
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(prealloc(input, nf, 8));
    for i in 0..nv {
        let Some((no, line)) = content_line(input)? else {
            return Err(MeshIoError::Truncated {
                format: F,
                element: "vertex",
                index: i,
                declared: nv,
                location: Location::Line(input.line() + 1),
            });
        };
        let loc = Location::Line(no);
        let mut p = [0.0f64; 3];
        let mut toks = tokens(line);
        for c in &mut p {
            let t = toks.next().ok_or_else(|| MeshIoError::Syntax {
                format: F,
                location: loc,
                message: format!("vertex {i}: fewer than 3 coordinates"),
            })?;
            *c = token_str(t).and_then(|s| s.parse().ok()).ok_or_else(|| MeshIoError::Syntax {
                format: F,
                location: loc,
                message: format!("vertex {i}: '{}' is not a number", excerpt(t)),
            })?;
        }
        if let Some(&c) = p.iter().find(|c| !c.is_finite()) {
            return Err(MeshIoError::NonFiniteCoordinate {
                format: F,
                element: format!("vertex {i}"),
                value: c,
                location: loc,
            });
        }
        positions.push(Vec3::new(p[0], p[1], p[2]));
    }
    let mut poly: Vec<u32> = Vec::new();
    for i in 0..nf {
        let Some((no, line)) = content_line(input)? else {
            return Err(MeshIoError::Truncated {
                format: F,
                element: "face",
                index: i,
                declared: nf,
                location: Location::Line(input.line() + 1),
            });
        };
        let loc = Location::Line(no);
        let syntax = |message: String| MeshIoError::Syntax {
            format: F,
            location: loc,
            message,
        };
        let mut toks = tokens(line);
        let k: i64 = toks
            .next()
            .and_then(token_str)
            .and_then(|s| s.parse().ok())
            .ok_or_else(|| syntax(format!("face {i}: the corner count is not an integer")))?;
        if k < 3 {
            return Err(MeshIoError::FaceTooSmall {
                format: F,
                face: i,
                count: k,
                location: loc,
            });
        }
        poly.clear();
        for _ in 0..k {
            let t = toks.next().ok_or_else(|| syntax(format!("face {i}: fewer than {k} indices")))?;
            let idx: i64 = token_str(t)
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| syntax(format!("face {i}: '{}' is not an index", excerpt(t))))?;
            if idx < 0 || idx as u64 >= nv {
                return Err(MeshIoError::IndexOutOfRange {
                    format: F,
                    face: i,
                    index: idx,
                    vertex_count: nv,
                    location: loc,
                });
            }
            poly.push(idx as u32);
        }
        if faces.len() + poly.len() - 2 > limits.max_faces {
            return Err(MeshIoError::LimitExceeded {
                element: "triangle",
                declared: (faces.len() + poly.len() - 2) as u64,
                limit: limits.max_faces,
            });
        }
        for j in 1..poly.len() - 1 {
            faces.push([poly[0], poly[j], poly[j + 1]]);
        }
    }
    if let Some((no, _)) = content_line(input)? {
        return Err(MeshIoError::CountMismatch {
            format: F,
            location: Location::Line(no),
            message: format!("data continues after the {nv} vertices and {nf} faces declared"),
        });
    }
    Ok(Mesh::new(positions, faces))
}

/// Writes plain OFF. Deterministic.
pub(crate) fn write<W: Write>(mesh: &Mesh, out: &mut W) -> Result<(), MeshIoError> {
    use std::io::Write as _;
    check_writable(mesh, F)?;
    let mut buf: Vec<u8> = Vec::with_capacity(1 << 20);
    let _ = write!(buf, "OFF\n{} {} 0\n", mesh.positions.len(), mesh.faces.len());
    for p in &mesh.positions {
        push_f64(&mut buf, p.x);
        buf.push(b' ');
        push_f64(&mut buf, p.y);
        buf.push(b' ');
        push_f64(&mut buf, p.z);
        buf.push(b'\n');
        if buf.len() >= 1 << 20 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    for f in &mesh.faces {
        let _ = writeln!(buf, "3 {} {} {}", f[0], f[1], f[2]);
        if buf.len() >= 1 << 20 {
            out.write_all(&buf)?;
            buf.clear();
        }
    }
    out.write_all(&buf)?;
    Ok(())
}
