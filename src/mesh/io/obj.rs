//! Wavefront OBJ (geometry subset).
//!
//! Read: `v x y z [w]` (`w` ignored), `v x y z r g b [a]` (vertex colours, `a` ignored),
//! `vn`, `vt u [v [w]]`, and `f` with corners `a`, `a/b`, `a//c` or `a/b/c`, 1-based or
//! negative (relative to the elements defined so far); polygons are fan-triangulated.
//! Indices must refer to elements already defined (as the format requires), so the error
//! names the line. Grouping, material, smoothing and free-form statements are ignored;
//! any other statement is an error (so garbage does not read as an empty mesh).
//!
//! The mesh model holds attributes per vertex, so `vn` / `vt` / colours are kept as extra
//! properties `nx ny nz` / `s t` / `red green blue` (`f64`) only where the mapping *is* per
//! vertex: every face corner of a vertex names the same normal (or a normal with the same
//! value). A file with `vn` lines and faces without normal indices keeps them only when
//! there is exactly one per vertex (mapped in order). Otherwise (seams: one vertex with
//! several normals or texture coordinates) the attribute is dropped: splitting the vertex
//! would cut the surface open, and keeping one of several values would be wrong.
//!
//! Written: `v` (with `r g b` when the mesh has `red green blue`; integer colours are
//! scaled by 1/255), `vt` from `s t`, `vn` from `nx ny nz`, one per vertex, and faces
//! referencing them per vertex. Other extra properties cannot be expressed in OBJ and are
//! not written.

use std::io::{Read, Write};

use super::input::{Input, excerpt, token_str, tokens};
use super::{Format, Location, MeshIoError, ReadLimits, check_writable, prealloc, push_f64};
use crate::mesh::{Mesh, ScalarKind, Vec3, VertexProperty};

const F: Format = Format::Obj;
const MAX_LINE: usize = 16 << 20;
const UNSET: u32 = u32::MAX;
const CONFLICT: u32 = u32::MAX - 1;

/// Statements that carry nothing for a triangle mesh.
const IGNORED: &[&[u8]] = &[
    b"o",
    b"g",
    b"s",
    b"mg",
    b"usemtl",
    b"mtllib",
    b"l",
    b"p",
    b"vp",
    b"cstype",
    b"deg",
    b"bmat",
    b"step",
    b"curv",
    b"curv2",
    b"surf",
    b"parm",
    b"trim",
    b"hole",
    b"scrv",
    b"sp",
    b"end",
    b"con",
    b"bevel",
    b"c_interp",
    b"d_interp",
    b"lod",
    b"usemap",
    b"maplib",
    b"shadow_obj",
    b"trace_obj",
    b"ctech",
    b"stech",
];

/// Per-vertex mapping of one face-corner attribute (normal or texture coordinate).
struct Mapping {
    /// For each vertex: the attribute index, `UNSET`, or `CONFLICT`.
    of_vertex: Vec<u32>,
    /// Some corner had no index for this attribute while others had one.
    missing: bool,
    used: bool,
}

impl Mapping {
    fn new() -> Self {
        Mapping {
            of_vertex: Vec::new(),
            missing: false,
            used: false,
        }
    }

    fn note<const N: usize>(&mut self, v: u32, a: Option<u32>, values: &[[f64; N]]) {
        let Some(a) = a else {
            self.missing = true;
            return;
        };
        self.used = true;
        let v = v as usize;
        if self.of_vertex.len() <= v {
            self.of_vertex.resize(v + 1, UNSET);
        }
        let cur = self.of_vertex[v];
        if cur == UNSET {
            self.of_vertex[v] = a;
        } else if cur != CONFLICT && cur != a {
            let same = values[cur as usize]
                .iter()
                .zip(&values[a as usize])
                .all(|(x, y)| x.to_bits() == y.to_bits());
            if !same {
                self.of_vertex[v] = CONFLICT;
            }
        }
    }

    /// Per-vertex values, when the mapping is per vertex.
    fn resolve<const N: usize>(&self, nv: usize, values: &[[f64; N]]) -> Option<Vec<[f64; N]>> {
        if values.is_empty() {
            return None;
        }
        if !self.used {
            // No face references them: keep only a one-to-one list.
            return (values.len() == nv).then(|| values.to_vec());
        }
        if self.missing || self.of_vertex.contains(&CONFLICT) {
            return None;
        }
        // One attribute per vertex referenced as `v/v/v` (what our writer emits): keep all,
        // including those of vertices no face uses.
        if values.len() == nv && self.of_vertex.iter().enumerate().all(|(v, &a)| a == UNSET || a as usize == v) {
            return Some(values.to_vec());
        }
        Some(
            (0..nv)
                .map(|v| match self.of_vertex.get(v) {
                    Some(&a) if a != UNSET => values[a as usize],
                    _ => [0.0; N], // vertex not used by any face
                })
                .collect(),
        )
    }
}

fn parse_f64(tok: &[u8]) -> Option<f64> {
    token_str(tok)?.parse().ok()
}

/// Resolves a 1-based or negative OBJ reference against `count` defined elements.
fn resolve(tok: &[u8], count: usize) -> Result<Option<u32>, String> {
    if tok.is_empty() {
        return Ok(None);
    }
    let i: i64 = token_str(tok)
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| format!("'{}' is not an index", excerpt(tok)))?;
    let r = if i > 0 {
        i - 1
    } else if i < 0 {
        count as i64 + i
    } else {
        return Err("index 0 (OBJ indices start at 1)".into());
    };
    if r < 0 || r >= count as i64 {
        return Err(format!("index {i} with {count} defined"));
    }
    Ok(Some(r as u32))
}

pub(crate) fn read<R: Read>(input: &mut Input<R>, limits: &ReadLimits) -> Result<Mesh, MeshIoError> {
    // ~30 bytes per `v` line and per `f` line at the least likely to be met in practice.
    let mut positions: Vec<Vec3> = Vec::with_capacity(prealloc(input, u64::MAX, 60));
    let mut faces: Vec<[u32; 3]> = Vec::with_capacity(prealloc(input, u64::MAX, 30));
    let mut colours: Vec<[f64; 3]> = Vec::new();
    let mut colour_missing = false;
    let mut normals: Vec<[f64; 3]> = Vec::new();
    let mut texcoords: Vec<[f64; 2]> = Vec::new();
    let (mut nmap, mut tmap) = (Mapping::new(), Mapping::new());
    let mut corners: Vec<(u32, Option<u32>, Option<u32>)> = Vec::new();
    let mut face_no = 0u64;
    while let Some((no, line)) = input.next_line(MAX_LINE)? {
        let loc = Location::Line(no);
        let syntax = |message: String| MeshIoError::Syntax {
            format: F,
            location: loc,
            message,
        };
        let line = match line.iter().position(|&b| b == b'#') {
            Some(i) => &line[..i],
            None => line,
        };
        let mut toks = tokens(line);
        let Some(kw) = toks.next() else { continue };
        match kw {
            b"v" => {
                let mut vals = [0.0f64; 7];
                let mut n = 0;
                for t in toks {
                    if n == 7 {
                        return Err(syntax(format!("vertex {}: more than 7 values", positions.len())));
                    }
                    vals[n] =
                        parse_f64(t).ok_or_else(|| syntax(format!("vertex {}: '{}' is not a number", positions.len(), excerpt(t))))?;
                    n += 1;
                }
                if n < 3 || n == 5 {
                    return Err(syntax(format!(
                        "vertex {}: {n} values (expected x y z [w] or x y z r g b)",
                        positions.len()
                    )));
                }
                if let Some(&c) = vals[..3].iter().find(|c| !c.is_finite()) {
                    return Err(MeshIoError::NonFiniteCoordinate {
                        format: F,
                        element: format!("vertex {}", positions.len()),
                        value: c,
                        location: loc,
                    });
                }
                if positions.len() >= limits.max_vertices {
                    return Err(MeshIoError::LimitExceeded {
                        element: "vertex",
                        declared: positions.len() as u64 + 1,
                        limit: limits.max_vertices,
                    });
                }
                if n >= 6 {
                    if colours.len() < positions.len() {
                        colour_missing = true;
                    }
                    colours.resize(positions.len(), [0.0; 3]);
                    colours.push([vals[3], vals[4], vals[5]]);
                } else if !colours.is_empty() {
                    colour_missing = true;
                }
                positions.push(Vec3::new(vals[0], vals[1], vals[2]));
            }
            b"vn" | b"vt" => {
                let mut vals = [0.0f64; 3];
                let mut n = 0;
                for t in toks {
                    if n == 3 {
                        return Err(syntax(format!("'{}' with more than 3 values", excerpt(kw))));
                    }
                    vals[n] = parse_f64(t).ok_or_else(|| syntax(format!("'{}' is not a number", excerpt(t))))?;
                    n += 1;
                }
                if kw == b"vn" {
                    if n != 3 {
                        return Err(syntax(format!("vn with {n} values")));
                    }
                    normals.push(vals);
                } else {
                    if n == 0 {
                        return Err(syntax("vt without values".into()));
                    }
                    texcoords.push([vals[0], vals[1]]);
                }
                if normals.len() + texcoords.len() > 3 * limits.max_vertices {
                    return Err(MeshIoError::LimitExceeded {
                        element: "vertex attribute",
                        declared: (normals.len() + texcoords.len()) as u64,
                        limit: 3 * limits.max_vertices,
                    });
                }
            }
            b"f" | b"fo" => {
                corners.clear();
                for t in toks {
                    let mut parts = t.split(|&b| b == b'/');
                    let (pv, pt, pn) = (
                        parts.next().unwrap_or_default(),
                        parts.next().unwrap_or_default(),
                        parts.next().unwrap_or_default(),
                    );
                    if parts.next().is_some() {
                        return Err(syntax(format!("face {face_no}: corner '{}' has more than 3 parts", excerpt(t))));
                    }
                    let v = match resolve(pv, positions.len()) {
                        Ok(Some(v)) => v,
                        Ok(None) => return Err(syntax(format!("face {face_no}: corner '{}' has no vertex index", excerpt(t)))),
                        Err(msg) => {
                            let index = token_str(pv).and_then(|s| s.parse::<i64>().ok());
                            return Err(match index {
                                Some(index) if index != 0 => MeshIoError::IndexOutOfRange {
                                    format: F,
                                    face: face_no,
                                    index,
                                    vertex_count: positions.len() as u64,
                                    location: loc,
                                },
                                _ => syntax(format!("face {face_no}: vertex {msg}")),
                            });
                        }
                    };
                    let vt = resolve(pt, texcoords.len()).map_err(|m| syntax(format!("face {face_no}: texture coordinate {m}")))?;
                    let vn = resolve(pn, normals.len()).map_err(|m| syntax(format!("face {face_no}: normal {m}")))?;
                    corners.push((v, vt, vn));
                }
                if corners.len() < 3 {
                    return Err(MeshIoError::FaceTooSmall {
                        format: F,
                        face: face_no,
                        count: corners.len() as i64,
                        location: loc,
                    });
                }
                if faces.len() + corners.len() - 2 > limits.max_faces {
                    return Err(MeshIoError::LimitExceeded {
                        element: "triangle",
                        declared: (faces.len() + corners.len() - 2) as u64,
                        limit: limits.max_faces,
                    });
                }
                for &(v, vt, vn) in &corners {
                    nmap.note(v, vn, &normals);
                    tmap.note(v, vt, &texcoords);
                }
                for i in 1..corners.len() - 1 {
                    faces.push([corners[0].0, corners[i].0, corners[i + 1].0]);
                }
                face_no += 1;
            }
            k if IGNORED.contains(&k) => {}
            k => return Err(syntax(format!("unknown statement '{}'", excerpt(k)))),
        }
    }
    let nv = positions.len();
    let mut vertex_props = Vec::new();
    let mut add = |names: &[&str], cols: Vec<Vec<f64>>| {
        for (name, values) in names.iter().zip(cols) {
            vertex_props.push(VertexProperty {
                name: (*name).into(),
                kind: ScalarKind::F64,
                values,
            });
        }
    };
    if let Some(n) = nmap.resolve(nv, &normals) {
        add(&["nx", "ny", "nz"], (0..3).map(|k| n.iter().map(|v| v[k]).collect()).collect());
    }
    if let Some(t) = tmap.resolve(nv, &texcoords) {
        add(&["s", "t"], (0..2).map(|k| t.iter().map(|v| v[k]).collect()).collect());
    }
    if !colours.is_empty() && !colour_missing && colours.len() == nv {
        add(
            &["red", "green", "blue"],
            (0..3).map(|k| colours.iter().map(|v| v[k]).collect()).collect(),
        );
    }
    Ok(Mesh {
        positions,
        faces,
        vertex_props,
        coordinates: None,
    })
}

fn find<'a>(mesh: &'a Mesh, names: &[&str]) -> Option<Vec<&'a VertexProperty>> {
    names.iter().map(|n| mesh.vertex_props.iter().find(|p| p.name == *n)).collect()
}

/// Writes OBJ text. Deterministic.
pub(crate) fn write<W: Write>(mesh: &Mesh, out: &mut W) -> Result<(), MeshIoError> {
    use std::io::Write as _;
    check_writable(mesh, F)?;
    let colours = find(mesh, &["red", "green", "blue"]);
    let normals = find(mesh, &["nx", "ny", "nz"]);
    let tex = find(mesh, &["s", "t"]);
    let mut buf: Vec<u8> = Vec::with_capacity(1 << 20);
    buf.extend_from_slice(b"# written by meshmend\n");
    let flush = |buf: &mut Vec<u8>, out: &mut W| -> Result<(), MeshIoError> {
        if buf.len() >= 1 << 20 {
            out.write_all(buf)?;
            buf.clear();
        }
        Ok(())
    };
    for (i, p) in mesh.positions.iter().enumerate() {
        buf.extend_from_slice(b"v ");
        push_f64(&mut buf, p.x);
        buf.push(b' ');
        push_f64(&mut buf, p.y);
        buf.push(b' ');
        push_f64(&mut buf, p.z);
        if let Some(c) = &colours {
            for prop in c {
                let v = prop.values[i];
                buf.push(b' ');
                push_f64(&mut buf, if prop.kind.is_integer() { v / 255.0 } else { v });
            }
        }
        buf.push(b'\n');
        flush(&mut buf, out)?;
    }
    for (props, kw) in [(&tex, &b"vt"[..]), (&normals, &b"vn"[..])] {
        if let Some(props) = props {
            for i in 0..mesh.positions.len() {
                buf.extend_from_slice(kw);
                for prop in props {
                    buf.push(b' ');
                    push_f64(&mut buf, prop.values[i]);
                }
                buf.push(b'\n');
                flush(&mut buf, out)?;
            }
        }
    }
    for f in &mesh.faces {
        buf.push(b'f');
        for &v in f {
            let v = v as u64 + 1;
            let _ = match (tex.is_some(), normals.is_some()) {
                (false, false) => write!(buf, " {v}"),
                (true, false) => write!(buf, " {v}/{v}"),
                (false, true) => write!(buf, " {v}//{v}"),
                (true, true) => write!(buf, " {v}/{v}/{v}"),
            };
        }
        buf.push(b'\n');
        flush(&mut buf, out)?;
    }
    out.write_all(&buf)?;
    Ok(())
}
