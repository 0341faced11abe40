//! STL, binary and ascii.
//!
//! STL stores every triangle with its own three corners, so the reader **welds** corners
//! whose coordinates are bitwise equal (after mapping `-0.0` to `+0.0`, which denote the
//! same point) into one vertex; without that every triangle would be a hole. Vertices are
//! numbered in order of first appearance, so the result is deterministic. Nothing else is
//! merged: near-coincident corners stay apart (welding by tolerance would move geometry).
//!
//! Binary is told from ascii by the size equation `84 + 50·n` when the size is known (a
//! binary header may itself start with `solid`), otherwise by whether the start is text
//! (UTF-8, a byte-order mark allowed) beginning with `solid`. Binary coordinates are `f32`; ascii coordinates are parsed and
//! written as `f64` (shortest round-trip text), so an ascii STL keeps full precision.
//! Facet normals are ignored when reading and recomputed from the corners when writing;
//! the binary attribute word is ignored and written as 0. STL has no vertex properties.

use std::collections::HashMap;
use std::io::{Read, Write};

use super::input::{Input, excerpt, token_str, tokens};
use super::{DETECT_BYTES, Format, Location, MeshIoError, ReadLimits, check_writable, prealloc, push_f64};
use crate::mesh::{Mesh, ScalarKind, Vec3};

const F: Format = Format::Stl;
const MAX_LINE: usize = 1 << 20;

fn count_field(first: &[u8]) -> Option<u32> {
    let b: [u8; 4] = first.get(80..84)?.try_into().ok()?;
    Some(u32::from_le_bytes(b))
}

const UTF8_BOM: &[u8] = b"\xef\xbb\xbf";

fn starts_with_solid(first: &[u8]) -> bool {
    first
        .strip_prefix(UTF8_BOM)
        .unwrap_or(first)
        .trim_ascii_start()
        .starts_with(b"solid")
}

/// Whether these bytes read as text: UTF-8 (the window may end inside a character) without
/// control characters other than whitespace. A solid named `Würfel` or a byte-order mark is
/// text (ASCII alone sent such files to the binary reader, which read part of the name as a
/// triangle count of hundreds of millions); a binary header's count and `f32` data are not.
fn is_text(bytes: &[u8]) -> bool {
    let valid = match std::str::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) if e.error_len().is_none() => std::str::from_utf8(&bytes[..e.valid_up_to()]).unwrap_or(""),
        Err(_) => return false,
    };
    valid.chars().all(|c| !c.is_control() || c.is_ascii_whitespace())
}

/// Whether these first bytes (and total size, if known) are a binary STL.
pub(crate) fn looks_binary(first: &[u8], total: Option<u64>) -> bool {
    let Some(n) = count_field(first) else { return false };
    match total {
        // With a known size only the exact size equation counts: random binary data is
        // "unknown format", not an STL with a lying count.
        Some(t) => t == 84 + 50 * n as u64,
        None => !is_text(&first[..84]),
    }
}

fn is_binary(first: &[u8], total: Option<u64>) -> bool {
    let Some(n) = count_field(first) else { return false };
    if total == Some(84 + 50 * n as u64) {
        return true;
    }
    !(starts_with_solid(first) && is_text(first))
}

struct Welder {
    /// Corner bits → vertex. The standard library's keyed SipHash, seeded per map: a fixed
    /// hash let a crafted file send every corner to one bucket (a quadratic weld; the keys
    /// are coordinates the file chooses bit by bit). Vertex numbers follow first appearance,
    /// not the map, so the output does not depend on the seed.
    map: HashMap<(u64, u64, u64), u32>,
    positions: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
    max_vertices: usize,
}

impl Welder {
    fn new(triangles: usize, max_vertices: usize) -> Self {
        // A closed surface has about half as many vertices as triangles.
        let v = triangles / 2 + 16;
        Welder {
            map: HashMap::with_capacity(v),
            positions: Vec::with_capacity(v),
            faces: Vec::with_capacity(triangles),
            max_vertices,
        }
    }

    #[inline]
    fn vertex(&mut self, p: [f64; 3]) -> Result<u32, MeshIoError> {
        let key = ((p[0] + 0.0).to_bits(), (p[1] + 0.0).to_bits(), (p[2] + 0.0).to_bits());
        let next = self.positions.len();
        let idx = *self.map.entry(key).or_insert(next as u32);
        if idx as usize == next {
            if next >= self.max_vertices {
                return Err(MeshIoError::LimitExceeded {
                    element: "vertex",
                    declared: next as u64 + 1,
                    limit: self.max_vertices,
                });
            }
            self.positions.push(Vec3::new(p[0], p[1], p[2]));
        }
        Ok(idx)
    }

    fn finish(self) -> Mesh {
        Mesh::new(self.positions, self.faces)
    }
}

fn check_finite(p: &[f64; 3], tri: u64, corner: usize, location: Location) -> Result<(), MeshIoError> {
    match p.iter().find(|c| !c.is_finite()) {
        Some(&c) => Err(MeshIoError::NonFiniteCoordinate {
            format: F,
            element: format!("triangle {tri} corner {corner}"),
            value: c,
            location,
        }),
        None => Ok(()),
    }
}

pub(crate) fn read<R: Read>(input: &mut Input<R>, limits: &ReadLimits) -> Result<Mesh, MeshIoError> {
    let total = input.total();
    let first = input.peek(DETECT_BYTES)?;
    if is_binary(first, total) {
        read_binary(input, limits)
    } else {
        // an editor's byte-order mark is not a keyword
        if first.starts_with(UTF8_BOM) {
            input.skip(UTF8_BOM.len() as u64)?;
        }
        read_ascii(input, limits)
    }
}

fn read_binary<R: Read>(input: &mut Input<R>, limits: &ReadLimits) -> Result<Mesh, MeshIoError> {
    let Some(_header) = input.need(80)? else {
        return Err(MeshIoError::Header {
            format: F,
            line: None,
            message: "shorter than the 80-byte binary header".into(),
        });
    };
    let Some(nb) = input.need(4)? else {
        return Err(MeshIoError::Header {
            format: F,
            line: None,
            message: "no triangle count after the 80-byte header".into(),
        });
    };
    let n = u32::from_le_bytes([nb[0], nb[1], nb[2], nb[3]]) as u64;
    if n > limits.max_faces as u64 {
        return Err(MeshIoError::LimitExceeded {
            element: "triangle",
            declared: n,
            limit: limits.max_faces,
        });
    }
    if let Some(rem) = input.remaining_hint()
        && rem != 50 * n
    {
        return Err(MeshIoError::CountMismatch {
            format: F,
            location: Location::Byte(80),
            message: format!("{n} triangles declared (need {} bytes), but {rem} bytes follow", 50 * n),
        });
    }
    let mut w = Welder::new(prealloc(input, n, 50), limits.max_vertices);
    for t in 0..n {
        let off = input.offset();
        let Some(rec) = input.need(50)? else {
            return Err(MeshIoError::Truncated {
                format: F,
                element: "triangle",
                index: t,
                declared: n,
                location: Location::Byte(off),
            });
        };
        let mut c = [0.0f64; 9];
        for (k, v) in c.iter_mut().enumerate() {
            let o = 12 + 4 * k;
            *v = f32::from_le_bytes([rec[o], rec[o + 1], rec[o + 2], rec[o + 3]]) as f64;
        }
        let mut tri = [0u32; 3];
        for (corner, t_idx) in tri.iter_mut().enumerate() {
            let p = [c[3 * corner], c[3 * corner + 1], c[3 * corner + 2]];
            check_finite(&p, t, corner, Location::Byte(off + 12 + 12 * corner as u64))?;
            *t_idx = w.vertex(p)?;
        }
        w.faces.push(tri);
    }
    if !input.peek(1)?.is_empty() {
        return Err(MeshIoError::CountMismatch {
            format: F,
            location: Location::Byte(input.offset()),
            message: format!("data continues after the {n} declared triangles"),
        });
    }
    // binary STL stores f32 coordinates
    let mut mesh = w.finish();
    mesh.coordinates = Some(ScalarKind::F32);
    Ok(mesh)
}

#[derive(Clone, Copy, PartialEq, Debug)]
enum St {
    Top,
    Solid,
    Normal,
    NormalCoord(u8),
    Outer,
    Loop,
    InLoop,
    Coord(u8),
    EndFacet,
}

fn read_ascii<R: Read>(input: &mut Input<R>, limits: &ReadLimits) -> Result<Mesh, MeshIoError> {
    // ~250 bytes per facet in typical ascii STL; pre-size from that, never from a count.
    let mut w = Welder::new(prealloc(input, u64::MAX, 250), limits.max_vertices);
    let mut st = St::Top;
    let mut corners: Vec<[f64; 3]> = Vec::new();
    let mut p = [0.0f64; 3];
    let mut solids = 0usize;
    let mut facet = 0u64;
    let mut last_line = 0;
    'lines: while let Some((no, line)) = input.next_line(MAX_LINE)? {
        last_line = no;
        let loc = Location::Line(no);
        for tok in tokens(line) {
            let syntax = |what: &str| MeshIoError::Syntax {
                format: F,
                location: loc,
                message: format!("expected {what}, found '{}'", excerpt(tok)),
            };
            st = match (st, tok) {
                (St::Top, b"solid") => {
                    solids += 1;
                    st = St::Solid;
                    continue 'lines; // the rest of the line is the solid's name
                }
                (St::Top, _) => return Err(syntax("'solid'")),
                (St::Solid, b"facet") => St::Normal,
                (St::Solid, b"endsolid") => {
                    st = St::Top;
                    continue 'lines;
                }
                (St::Solid, _) => return Err(syntax("'facet' or 'endsolid'")),
                (St::Normal, b"normal") => St::NormalCoord(0),
                (St::Normal, _) => return Err(syntax("'normal'")),
                (St::NormalCoord(k), _) => {
                    token_str(tok)
                        .and_then(|s| s.parse::<f64>().ok())
                        .ok_or_else(|| syntax("a number"))?;
                    if k == 2 { St::Outer } else { St::NormalCoord(k + 1) }
                }
                (St::Outer, b"outer") => St::Loop,
                (St::Outer, _) => return Err(syntax("'outer'")),
                (St::Loop, b"loop") => {
                    corners.clear();
                    St::InLoop
                }
                (St::Loop, _) => return Err(syntax("'loop'")),
                (St::InLoop, b"vertex") => St::Coord(0),
                (St::InLoop, b"endloop") => St::EndFacet,
                (St::InLoop, _) => return Err(syntax("'vertex' or 'endloop'")),
                (St::Coord(k), _) => {
                    p[k as usize] = token_str(tok)
                        .and_then(|s| s.parse::<f64>().ok())
                        .ok_or_else(|| syntax("a number"))?;
                    if k == 2 {
                        check_finite(&p, facet, corners.len(), loc)?;
                        corners.push(p);
                        St::InLoop
                    } else {
                        St::Coord(k + 1)
                    }
                }
                (St::EndFacet, b"endfacet") => {
                    if corners.len() < 3 {
                        return Err(MeshIoError::FaceTooSmall {
                            format: F,
                            face: facet,
                            count: corners.len() as i64,
                            location: loc,
                        });
                    }
                    if w.faces.len() + corners.len() - 2 > limits.max_faces {
                        return Err(MeshIoError::LimitExceeded {
                            element: "triangle",
                            declared: (w.faces.len() + corners.len() - 2) as u64,
                            limit: limits.max_faces,
                        });
                    }
                    let idx: Vec<u32> = corners.iter().map(|&c| w.vertex(c)).collect::<Result<_, _>>()?;
                    for i in 1..idx.len() - 1 {
                        w.faces.push([idx[0], idx[i], idx[i + 1]]);
                    }
                    facet += 1;
                    St::Solid
                }
                (St::EndFacet, _) => return Err(syntax("'endfacet'")),
            };
        }
    }
    match st {
        // A missing final `endsolid` is common and harmless.
        St::Top | St::Solid if solids > 0 => Ok(w.finish()),
        St::Top | St::Solid => Err(MeshIoError::Header {
            format: F,
            line: None,
            message: "no 'solid' found".into(),
        }),
        _ => Err(MeshIoError::Truncated {
            format: F,
            element: "facet",
            index: facet,
            declared: facet + 1,
            location: Location::Line(last_line + 1),
        }),
    }
}

fn unit_normal(t: [Vec3; 3]) -> Vec3 {
    let n = (t[1] - t[0]).cross(&(t[2] - t[0]));
    let len = n.norm();
    if len > 0.0 && len.is_finite() { n / len } else { Vec3::zeros() }
}

/// Writes binary (`f32` corners) or ascii (`f64` corners) STL. Deterministic.
pub(crate) fn write<W: Write>(mesh: &Mesh, out: &mut W, binary: bool) -> Result<(), MeshIoError> {
    check_writable(mesh, F)?;
    let mut buf: Vec<u8> = Vec::with_capacity(1 << 20);
    if binary {
        let n = u32::try_from(mesh.faces.len()).map_err(|_| MeshIoError::Unwritable {
            format: F,
            message: "more than 2^32 triangles".into(),
        })?;
        let mut header = [b' '; 80];
        let title = b"binary STL written by meshmend";
        header[..title.len()].copy_from_slice(title);
        if let Some(i) = mesh.positions.iter().position(|p| p.iter().any(|&c| !(c as f32).is_finite())) {
            return Err(MeshIoError::Unwritable {
                format: F,
                message: format!("vertex {i} does not fit binary STL's 32-bit floats (write ascii STL)"),
            });
        }
        buf.extend_from_slice(&header);
        buf.extend_from_slice(&n.to_le_bytes());
        for f in 0..mesh.faces.len() {
            let t = mesh.triangle(f).map(|p| p.map(|c| c as f32 as f64));
            for c in unit_normal(t).iter().chain(t.iter().flat_map(|p| p.iter())) {
                buf.extend_from_slice(&(*c as f32).to_le_bytes());
            }
            buf.extend_from_slice(&[0, 0]);
            if buf.len() >= 1 << 20 {
                out.write_all(&buf)?;
                buf.clear();
            }
        }
    } else {
        buf.extend_from_slice(b"solid meshmend\n");
        for f in 0..mesh.faces.len() {
            let t = mesh.triangle(f);
            let n = unit_normal(t);
            buf.extend_from_slice(b"facet normal ");
            push_xyz(&mut buf, &n);
            buf.extend_from_slice(b"\n outer loop\n");
            for p in &t {
                buf.extend_from_slice(b"  vertex ");
                push_xyz(&mut buf, p);
                buf.push(b'\n');
            }
            buf.extend_from_slice(b" endloop\nendfacet\n");
            if buf.len() >= 1 << 20 {
                out.write_all(&buf)?;
                buf.clear();
            }
        }
        buf.extend_from_slice(b"endsolid meshmend\n");
    }
    out.write_all(&buf)?;
    Ok(())
}

fn push_xyz(buf: &mut Vec<u8>, p: &Vec3) {
    push_f64(buf, p.x);
    buf.push(b' ');
    push_f64(buf, p.y);
    buf.push(b' ');
    push_f64(buf, p.z);
}
