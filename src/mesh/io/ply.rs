//! PLY: ascii, binary little endian and binary big endian, read and written.
//!
//! # How ply-rs-bw is used, and why the body is hand-read
//! The header is parsed by `ply-rs-bw` 4.x (`Parser::read_header`), which owns the grammar
//! (types and their aliases such as `float32`/`uint8`, `format`, `element`, `property list`).
//! Before handing it over we cut the header out ourselves (bounded to 1 MiB, first line
//! must be `ply`) and reject duplicate element or property names, which its `IndexMap`
//! would otherwise silently merge into a wrong record layout.
//!
//! The body is read by this module, not by `ply-rs-bw`'s payload reader. Measured with
//! `examples/read_bench.rs` (release, one thread, file in the page cache; 999,698
//! triangles, 501,264 vertices with `double` coordinates, 22.9 MiB in memory; best of 5):
//!
//! | file (size)                  | this reader | peak RSS  | ply-rs-bw `PropertyAccess` | peak RSS  |
//! |------------------------------|-------------|-----------|----------------------------|-----------|
//! | binary little endian (25 MB) | 472 MB/s    | 25.7 MiB  | 108 MB/s                   | 79.2 MiB  |
//! | binary big endian (25 MB)    | 461 MB/s    | 25.7 MiB  | 116 MB/s                   | 79.2 MiB  |
//! | ascii (52 MB)                | 179 MB/s    | 25.8 MiB  | 85 MB/s                    | 79.1 MiB  |
//!
//! (peak RSS includes a 2.4 MiB process baseline.) The generic path — one struct per
//! element, a `Vec` per face, a string match per property — misses the 200 MB/s target and
//! needs 3.3× the mesh's memory; [`read_with_ply_rs_payload`] keeps it for this comparison
//! and for differential tests. The hand-written body reader decodes each record straight
//! into the mesh's columns from one 256 KiB buffer and pre-sizes them from the header
//! (capped by the bytes actually left), so peak memory is the mesh plus that buffer. It also
//! lets every error name the element and its byte offset or line.
//!
//! # What is kept
//! - `vertex`: `x y z` (any scalar type) become positions; every other *scalar* vertex
//!   property (colour `uchar`, normals `float`, `confidence`, …) is kept as a
//!   [`VertexProperty`] with its scalar type and written back with it. Vertex *list*
//!   properties are read past and dropped.
//! - `face`: the list named `vertex_indices` or `vertex_index`, with any integer count and
//!   index types, fan-triangulated. Other face properties are read past and dropped.
//! - Other elements (`edge`, `material`, …) and comments are read past and dropped.
//!
//! # What is written
//! `x y z` as `float` when every coordinate is exactly an `f32` (lossless and half the
//! size) or the mesh was read from a `float` file (so a filled `float` scan stays `float`, its
//! new vertices rounded to f32), else `double`; the extra properties with their own types;
//! faces as `list uchar int vertex_indices` (`uint` beyond 2^31 vertices). Text values use Rust's
//! shortest round-trip formatting, so any write → read → write is byte-identical.

use std::io::{Cursor, Read, Write};

use ply_rs_bw::parser::{Parser, Reader};
use ply_rs_bw::ply::{
    Addable, DefaultElement, ElementDef, Encoding, Header, PropertyAccess, PropertyAccessResult, PropertyDef, PropertyType, ScalarType,
    Version,
};
use ply_rs_bw::writer::Writer;

use super::input::{Input, excerpt, token_str, tokens};
use super::{Format, Location, MeshIoError, ReadLimits, check_writable, prealloc, push_f64};
use crate::mesh::{Mesh, ScalarKind, Vec3, VertexProperty};

const F: Format = Format::Ply;
const MAX_HEADER_BYTES: usize = 1 << 20;
const MAX_HEADER_LINE: usize = 64 * 1024;
const MAX_BODY_LINE: usize = 16 << 20;

/// PLY body encodings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum PlyEncoding {
    Ascii,
    BinaryLittleEndian,
    BinaryBigEndian,
}

fn kind_of(t: &ScalarType) -> ScalarKind {
    match t {
        ScalarType::Char => ScalarKind::I8,
        ScalarType::UChar => ScalarKind::U8,
        ScalarType::Short => ScalarKind::I16,
        ScalarType::UShort => ScalarKind::U16,
        ScalarType::Int => ScalarKind::I32,
        ScalarType::UInt => ScalarKind::U32,
        ScalarType::Float => ScalarKind::F32,
        ScalarType::Double => ScalarKind::F64,
    }
}

fn scalar_of(k: ScalarKind) -> ScalarType {
    match k {
        ScalarKind::I8 => ScalarType::Char,
        ScalarKind::U8 => ScalarType::UChar,
        ScalarKind::I16 => ScalarType::Short,
        ScalarKind::U16 => ScalarType::UShort,
        ScalarKind::I32 => ScalarType::Int,
        ScalarKind::U32 => ScalarType::UInt,
        ScalarKind::F32 => ScalarType::Float,
        ScalarKind::F64 => ScalarType::Double,
    }
}

fn size_of(k: ScalarKind) -> usize {
    match k {
        ScalarKind::I8 | ScalarKind::U8 => 1,
        ScalarKind::I16 | ScalarKind::U16 => 2,
        ScalarKind::I32 | ScalarKind::U32 | ScalarKind::F32 => 4,
        ScalarKind::F64 => 8,
    }
}

fn int_range(k: ScalarKind) -> Option<(i64, i64)> {
    Some(match k {
        ScalarKind::I8 => (i8::MIN as i64, i8::MAX as i64),
        ScalarKind::U8 => (0, u8::MAX as i64),
        ScalarKind::I16 => (i16::MIN as i64, i16::MAX as i64),
        ScalarKind::U16 => (0, u16::MAX as i64),
        ScalarKind::I32 => (i32::MIN as i64, i32::MAX as i64),
        ScalarKind::U32 => (0, u32::MAX as i64),
        ScalarKind::F32 | ScalarKind::F64 => return None,
    })
}

macro_rules! num {
    ($t:ty, $n:expr, $b:expr, $big:expr) => {{
        let mut a = [0u8; $n];
        a.copy_from_slice(&$b[..$n]);
        if $big { <$t>::from_be_bytes(a) } else { <$t>::from_le_bytes(a) }
    }};
}

/// Decodes one scalar; `b` holds at least `size_of(k)` bytes (guaranteed by the caller's
/// `need`, not by the file).
#[inline(always)]
fn decode<const BIG: bool>(k: ScalarKind, b: &[u8]) -> f64 {
    match k {
        ScalarKind::I8 => b[0] as i8 as f64,
        ScalarKind::U8 => b[0] as f64,
        ScalarKind::I16 => num!(i16, 2, b, BIG) as f64,
        ScalarKind::U16 => num!(u16, 2, b, BIG) as f64,
        ScalarKind::I32 => num!(i32, 4, b, BIG) as f64,
        ScalarKind::U32 => num!(u32, 4, b, BIG) as f64,
        ScalarKind::F32 => num!(f32, 4, b, BIG) as f64,
        ScalarKind::F64 => num!(f64, 8, b, BIG),
    }
}

/// Decodes an integer scalar (counts and indices; float types are refused in the header).
#[inline(always)]
fn decode_int<const BIG: bool>(k: ScalarKind, b: &[u8]) -> i64 {
    match k {
        ScalarKind::I8 => b[0] as i8 as i64,
        ScalarKind::U8 => b[0] as i64,
        ScalarKind::I16 => num!(i16, 2, b, BIG) as i64,
        ScalarKind::U16 => num!(u16, 2, b, BIG) as i64,
        ScalarKind::I32 => num!(i32, 4, b, BIG) as i64,
        ScalarKind::U32 => num!(u32, 4, b, BIG) as i64,
        // Unreachable by construction (the plan refuses float counts/indices); a value that
        // can never be a valid count or index keeps this panic-free anyway.
        ScalarKind::F32 | ScalarKind::F64 => -1,
    }
}

// ---------------------------------------------------------------------------------------
// Header
// ---------------------------------------------------------------------------------------

fn header_err(line: Option<usize>, message: impl Into<String>) -> MeshIoError {
    MeshIoError::Header {
        format: F,
        line,
        message: message.into(),
    }
}

/// Cuts the header out of the input (through `end_header`), checks what ply-rs-bw would
/// silently merge, and parses it with ply-rs-bw.
fn read_header<R: Read>(input: &mut Input<R>) -> Result<Header, MeshIoError> {
    let mut bytes = Vec::with_capacity(512);
    let mut elements: Vec<(Vec<u8>, Vec<Vec<u8>>)> = Vec::new();
    loop {
        let Some((no, line)) = input.next_line(MAX_HEADER_LINE)? else {
            return Err(header_err(None, "the header has no 'end_header' line"));
        };
        if no == 1 && line.trim_ascii_end() != b"ply" {
            return Err(header_err(Some(1), "not a PLY file: the first line is not 'ply'"));
        }
        let start = bytes.len();
        bytes.extend_from_slice(line);
        bytes.push(b'\n');
        // Comments are dropped anyway; a Latin-1 byte in one must not fail ply-rs-bw's
        // UTF-8 line reader.
        if line.starts_with(b"comment") || line.starts_with(b"obj_info") {
            bytes[start..].iter_mut().filter(|b| !b.is_ascii()).for_each(|b| *b = b'?');
        }
        if bytes.len() > MAX_HEADER_BYTES {
            return Err(header_err(Some(no), format!("the header is longer than {MAX_HEADER_BYTES} bytes")));
        }
        let mut toks = tokens(line);
        match toks.next() {
            Some(b"element") => {
                let name = toks.next().unwrap_or_default().to_vec();
                if elements.iter().any(|(n, _)| *n == name) {
                    return Err(header_err(Some(no), format!("element '{}' is declared twice", excerpt(&name))));
                }
                elements.push((name, Vec::new()));
            }
            Some(b"property") => {
                let name = toks.last().unwrap_or_default().to_vec();
                if let Some((ename, props)) = elements.last_mut() {
                    if props.contains(&name) {
                        return Err(header_err(
                            Some(no),
                            format!("property '{}' of element '{}' is declared twice", excerpt(&name), excerpt(ename)),
                        ));
                    }
                    props.push(name);
                }
            }
            Some(b"end_header") => break,
            _ => {}
        }
    }
    let mut reader = Reader::new(Cursor::new(&bytes[..]));
    Parser::<DefaultElement>::new().read_header(&mut reader).map_err(|e| {
        let msg = e.to_string();
        // ply-rs-bw prefixes "Line N: "; we report the line as a field instead.
        let msg = match (e.line(), msg.split_once(": ")) {
            (Some(_), Some((pre, rest))) if pre.starts_with("Line ") => rest.to_string(),
            _ => msg,
        };
        header_err(e.line(), msg.replace('\n', " ").replace('\t', ""))
    })
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Slot {
    X,
    Y,
    Z,
    Prop(usize),
    FaceIndices,
    Skip,
}

#[derive(Clone, Copy, Debug)]
struct PropPlan {
    /// Scalar type, or list item type.
    kind: ScalarKind,
    /// `Some(count type)` for a list.
    count: Option<ScalarKind>,
    slot: Slot,
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Role {
    Vertex,
    Face,
    Other,
}

#[derive(Debug)]
struct ElemPlan {
    name: String,
    count: u64,
    role: Role,
    props: Vec<PropPlan>,
    /// Record size in bytes when the element has no lists.
    fixed: Option<usize>,
    /// Smallest possible binary record.
    min_bin: u64,
}

struct Plan {
    elems: Vec<ElemPlan>,
    vertex_count: u64,
    face_count: u64,
    prop_names: Vec<(String, ScalarKind)>,
    /// The scalar types of `x`, `y` and `z`.
    coordinate_kinds: [Option<ScalarKind>; 3],
}

fn plan(header: &Header) -> Result<Plan, MeshIoError> {
    let mut elems = Vec::new();
    let mut prop_names = Vec::new();
    let mut coordinate_kinds = [None; 3];
    let (mut vertex_count, mut face_count) = (0u64, 0u64);
    for (name, def) in &header.elements {
        let role = match name.as_str() {
            "vertex" => Role::Vertex,
            "face" => Role::Face,
            _ => Role::Other,
        };
        let count = def.count as u64;
        if def.properties.is_empty() && count > 0 {
            // Zero-byte records would let a huge count spin without reading anything.
            return Err(header_err(None, format!("element '{name}' has {count} entries but no properties")));
        }
        let mut props = Vec::new();
        let mut seen = [false; 3];
        let mut have_indices = false;
        for (pname, pdef) in &def.properties {
            let p = match &pdef.data_type {
                PropertyType::Scalar(t) => {
                    let kind = kind_of(t);
                    let slot = match (role, pname.as_str()) {
                        (Role::Vertex, "x") => Slot::X,
                        (Role::Vertex, "y") => Slot::Y,
                        (Role::Vertex, "z") => Slot::Z,
                        (Role::Vertex, _) => {
                            prop_names.push((pname.clone(), kind));
                            Slot::Prop(prop_names.len() - 1)
                        }
                        _ => Slot::Skip,
                    };
                    let axis = match slot {
                        Slot::X => Some(0),
                        Slot::Y => Some(1),
                        Slot::Z => Some(2),
                        _ => None,
                    };
                    if let Some(a) = axis {
                        seen[a] = true;
                        coordinate_kinds[a] = Some(kind);
                    }
                    PropPlan { kind, count: None, slot }
                }
                PropertyType::List(ct, it) => {
                    let (ck, ik) = (kind_of(ct), kind_of(it));
                    if int_range(ck).is_none() {
                        return Err(header_err(None, format!("list '{name}.{pname}' has a non-integer count type")));
                    }
                    let is_indices = role == Role::Face && (pname == "vertex_indices" || pname == "vertex_index");
                    if is_indices && int_range(ik).is_none() {
                        return Err(header_err(None, format!("face list '{pname}' has non-integer indices")));
                    }
                    if role == Role::Vertex && matches!(pname.as_str(), "x" | "y" | "z") {
                        return Err(header_err(None, format!("vertex coordinate '{pname}' is a list")));
                    }
                    let slot = if is_indices && !have_indices {
                        have_indices = true;
                        Slot::FaceIndices
                    } else {
                        Slot::Skip
                    };
                    PropPlan {
                        kind: ik,
                        count: Some(ck),
                        slot,
                    }
                }
            };
            props.push(p);
        }
        match role {
            Role::Vertex => {
                if let Some(i) = seen.iter().position(|s| !s) {
                    return Err(header_err(
                        None,
                        format!("the vertex element has no '{}' property", ["x", "y", "z"][i]),
                    ));
                }
                vertex_count = count;
            }
            Role::Face => {
                if !have_indices {
                    // The trap ply-rs-bw's default setters set: silently reading no faces.
                    return Err(header_err(
                        None,
                        "the face element has no 'vertex_indices' (or 'vertex_index') list",
                    ));
                }
                face_count = count;
            }
            Role::Other => {}
        }
        let fixed = props
            .iter()
            .all(|p| p.count.is_none())
            .then(|| props.iter().map(|p| size_of(p.kind)).sum());
        let min_bin = props
            .iter()
            .map(|p| match p.count {
                None => size_of(p.kind) as u64,
                Some(c) if p.slot == Slot::FaceIndices => (size_of(c) + 3 * size_of(p.kind)) as u64,
                Some(c) => size_of(c) as u64,
            })
            .sum();
        elems.push(ElemPlan {
            name: name.clone(),
            count,
            role,
            props,
            fixed,
            min_bin,
        });
    }
    if prop_names.len() > MAX_VERTEX_PROPERTIES {
        // Each kept value costs 8 bytes per vertex whatever its type on disk, so without a cap
        // a file of many one-byte properties took 8× its size in memory within the vertex limit.
        return Err(MeshIoError::LimitExceeded {
            element: "extra vertex property",
            declared: prop_names.len() as u64,
            limit: MAX_VERTEX_PROPERTIES,
        });
    }
    Ok(Plan {
        elems,
        vertex_count,
        face_count,
        prop_names,
        coordinate_kinds,
    })
}

/// Most extra scalar vertex properties a PLY may carry (normals, colour, texture coordinates
/// and a scanner's quality values are a dozen or so).
pub const MAX_VERTEX_PROPERTIES: usize = 32;

// ---------------------------------------------------------------------------------------
// Body
// ---------------------------------------------------------------------------------------

struct Builder {
    positions: Vec<Vec3>,
    faces: Vec<[u32; 3]>,
    props: Vec<Vec<f64>>,
    poly: Vec<u32>,
    vertex_count: u64,
    max_faces: usize,
    /// Faces (polygons) read so far, for error messages.
    face_index: u64,
}

impl Builder {
    #[inline]
    fn push_vertex(&mut self, p: [f64; 3], index: u64, location: impl Fn() -> Location) -> Result<(), MeshIoError> {
        if let Some(&c) = p.iter().find(|c| !c.is_finite()) {
            return Err(MeshIoError::NonFiniteCoordinate {
                format: F,
                element: format!("vertex {index}"),
                value: c,
                location: location(),
            });
        }
        self.positions.push(Vec3::new(p[0], p[1], p[2]));
        Ok(())
    }

    #[inline]
    fn check_index(&self, idx: i64, location: impl Fn() -> Location) -> Result<u32, MeshIoError> {
        if idx < 0 || idx as u64 >= self.vertex_count {
            return Err(MeshIoError::IndexOutOfRange {
                format: F,
                face: self.face_index,
                index: idx,
                vertex_count: self.vertex_count,
                location: location(),
            });
        }
        Ok(idx as u32)
    }

    /// Whether a polygon of `corners` (≥ 3) corners still fits the triangle limit; checked as
    /// soon as its count is read, so that a huge declared polygon fails before its indices
    /// are gathered (they were gathered first: gigabytes for a count of 2³¹).
    fn check_polygon(&self, corners: u64) -> Result<(), MeshIoError> {
        let declared = self.faces.len() as u64 + corners.saturating_sub(2);
        if declared > self.max_faces as u64 {
            return Err(MeshIoError::LimitExceeded {
                element: "triangle",
                declared,
                limit: self.max_faces,
            });
        }
        Ok(())
    }

    /// Fan-triangulates `self.poly`.
    fn emit_polygon(&mut self) -> Result<(), MeshIoError> {
        let n = self.poly.len();
        self.check_polygon(n as u64)?;
        let p0 = self.poly[0];
        for i in 1..n - 1 {
            self.faces.push([p0, self.poly[i], self.poly[i + 1]]);
        }
        Ok(())
    }
}

pub(crate) fn read<R: Read>(input: &mut Input<R>, limits: &ReadLimits) -> Result<Mesh, MeshIoError> {
    let header = read_header(input)?;
    let plan = plan(&header)?;
    if plan.vertex_count > limits.max_vertices as u64 {
        return Err(MeshIoError::LimitExceeded {
            element: "vertex",
            declared: plan.vertex_count,
            limit: limits.max_vertices,
        });
    }
    if plan.face_count > limits.max_faces as u64 {
        return Err(MeshIoError::LimitExceeded {
            element: "face",
            declared: plan.face_count,
            limit: limits.max_faces,
        });
    }
    let ascii = header.encoding == Encoding::Ascii;
    // A header whose counts cannot fit in the rest of the file is caught before reading.
    if let Some(rem) = input.remaining_hint() {
        let need: u128 = plan
            .elems
            .iter()
            .map(|e| e.count as u128 * if ascii { 2 * e.props.len() as u128 } else { e.min_bin as u128 })
            .sum();
        let slack = if ascii { 1 } else { 0 };
        if need > rem as u128 + slack {
            return Err(MeshIoError::CountMismatch {
                format: F,
                location: Location::Byte(input.offset()),
                message: format!("the header's element counts need at least {need} bytes, but only {rem} follow the header"),
            });
        }
    }
    let (vmin, fmin) = plan.elems.iter().fold((1, 1), |acc, e| match e.role {
        Role::Vertex => (if ascii { 2 * e.props.len() as u64 } else { e.min_bin }, acc.1),
        Role::Face => (acc.0, if ascii { 8 } else { e.min_bin }),
        Role::Other => acc,
    });
    let nv_alloc = prealloc(input, plan.vertex_count, vmin);
    let mut b = Builder {
        positions: Vec::with_capacity(nv_alloc),
        faces: Vec::with_capacity(prealloc(input, plan.face_count, fmin)),
        props: plan.prop_names.iter().map(|_| Vec::with_capacity(nv_alloc)).collect(),
        poly: Vec::new(),
        vertex_count: plan.vertex_count,
        max_faces: limits.max_faces,
        face_index: 0,
    };
    match header.encoding {
        Encoding::Ascii => read_ascii_body(input, &plan, &mut b)?,
        Encoding::BinaryLittleEndian => read_binary_body::<R, false>(input, &plan, &mut b)?,
        Encoding::BinaryBigEndian => read_binary_body::<R, true>(input, &plan, &mut b)?,
    }
    let vertex_props = plan
        .prop_names
        .into_iter()
        .zip(b.props)
        .map(|((name, kind), values)| VertexProperty { name, kind, values })
        .collect();
    // One stored type for all three axes, or no hint (integer or mixed coordinates).
    let coordinates = match plan.coordinate_kinds {
        [Some(k), Some(y), Some(z)] if k == y && k == z && matches!(k, ScalarKind::F32 | ScalarKind::F64) => Some(k),
        _ => None,
    };
    Ok(Mesh {
        positions: b.positions,
        faces: b.faces,
        vertex_props,
        coordinates,
    })
}

fn truncated(e: &ElemPlan, index: u64, location: Location) -> MeshIoError {
    let element = match e.role {
        Role::Vertex => "vertex",
        Role::Face => "face",
        Role::Other => "element",
    };
    MeshIoError::Truncated {
        format: F,
        element,
        index,
        declared: e.count,
        location,
    }
}

fn read_binary_body<R: Read, const BIG: bool>(input: &mut Input<R>, plan: &Plan, b: &mut Builder) -> Result<(), MeshIoError> {
    for e in &plan.elems {
        match (e.role, e.fixed) {
            (Role::Vertex, Some(rec)) => {
                for i in 0..e.count {
                    let off = input.offset();
                    let Some(bytes) = input.need(rec)? else {
                        return Err(truncated(e, i, Location::Byte(off)));
                    };
                    let mut p = [0.0f64; 3];
                    let mut o = 0;
                    for f in &e.props {
                        let v = decode::<BIG>(f.kind, &bytes[o..]);
                        o += size_of(f.kind);
                        match f.slot {
                            Slot::X => p[0] = v,
                            Slot::Y => p[1] = v,
                            Slot::Z => p[2] = v,
                            Slot::Prop(j) => b.props[j].push(v),
                            Slot::FaceIndices | Slot::Skip => {}
                        }
                    }
                    b.push_vertex(p, i, || Location::Byte(off))?;
                }
            }
            (Role::Vertex, None) => {
                for i in 0..e.count {
                    let off = input.offset();
                    let mut p = [0.0f64; 3];
                    for f in &e.props {
                        match f.count {
                            None => {
                                let Some(bytes) = input.need(size_of(f.kind))? else {
                                    return Err(truncated(e, i, Location::Byte(off)));
                                };
                                let v = decode::<BIG>(f.kind, bytes);
                                match f.slot {
                                    Slot::X => p[0] = v,
                                    Slot::Y => p[1] = v,
                                    Slot::Z => p[2] = v,
                                    Slot::Prop(j) => b.props[j].push(v),
                                    Slot::FaceIndices | Slot::Skip => {}
                                }
                            }
                            Some(ck) => skip_list::<R, BIG>(input, ck, f.kind, e, i, off)?,
                        }
                    }
                    b.push_vertex(p, i, || Location::Byte(off))?;
                }
            }
            (Role::Face, _) => {
                for i in 0..e.count {
                    let off = input.offset();
                    b.face_index = i;
                    for f in &e.props {
                        match (f.slot, f.count) {
                            (Slot::FaceIndices, Some(ck)) => {
                                let Some(cb) = input.need(size_of(ck))? else {
                                    return Err(truncated(e, i, Location::Byte(off)));
                                };
                                let k = decode_int::<BIG>(ck, cb);
                                if k < 3 {
                                    return Err(MeshIoError::FaceTooSmall {
                                        format: F,
                                        face: i,
                                        count: k,
                                        location: Location::Byte(off),
                                    });
                                }
                                b.check_polygon(k as u64)?;
                                let isz = size_of(f.kind);
                                b.poly.clear();
                                let total = k as u64 * isz as u64;
                                if total <= 4096 {
                                    let Some(ib) = input.need(total as usize)? else {
                                        return Err(truncated(e, i, Location::Byte(off)));
                                    };
                                    for c in ib.chunks_exact(isz) {
                                        let idx = b.check_index(decode_int::<BIG>(f.kind, c), || Location::Byte(off))?;
                                        b.poly.push(idx);
                                    }
                                } else {
                                    // A huge declared list is read item by item, so memory
                                    // follows the bytes actually present.
                                    for _ in 0..k {
                                        let Some(c) = input.need(isz)? else {
                                            return Err(truncated(e, i, Location::Byte(off)));
                                        };
                                        let idx = b.check_index(decode_int::<BIG>(f.kind, c), || Location::Byte(off))?;
                                        b.poly.push(idx);
                                    }
                                }
                                b.emit_polygon()?;
                            }
                            (_, None) => {
                                if !input.skip(size_of(f.kind) as u64)? {
                                    return Err(truncated(e, i, Location::Byte(off)));
                                }
                            }
                            (_, Some(ck)) => skip_list::<R, BIG>(input, ck, f.kind, e, i, off)?,
                        }
                    }
                }
            }
            (Role::Other, Some(rec)) => {
                let off = input.offset();
                if !input.skip(e.count.saturating_mul(rec as u64))? {
                    return Err(truncated(e, (input.offset() - off) / rec as u64, Location::Byte(input.offset())));
                }
            }
            (Role::Other, None) => {
                for i in 0..e.count {
                    let off = input.offset();
                    for f in &e.props {
                        match f.count {
                            None => {
                                if !input.skip(size_of(f.kind) as u64)? {
                                    return Err(truncated(e, i, Location::Byte(off)));
                                }
                            }
                            Some(ck) => skip_list::<R, BIG>(input, ck, f.kind, e, i, off)?,
                        }
                    }
                }
            }
        }
    }
    if let Some(off) = input.rest_is_whitespace()? {
        return Err(MeshIoError::CountMismatch {
            format: F,
            location: Location::Byte(off),
            message: "data continues after the last declared element".into(),
        });
    }
    Ok(())
}

fn skip_list<R: Read, const BIG: bool>(
    input: &mut Input<R>,
    ck: ScalarKind,
    ik: ScalarKind,
    e: &ElemPlan,
    i: u64,
    off: u64,
) -> Result<(), MeshIoError> {
    let Some(cb) = input.need(size_of(ck))? else {
        return Err(truncated(e, i, Location::Byte(off)));
    };
    let k = decode_int::<BIG>(ck, cb);
    if k < 0 {
        return Err(MeshIoError::Syntax {
            format: F,
            location: Location::Byte(off),
            message: format!("{} {i}: negative list length {k}", e.name),
        });
    }
    if !input.skip(k as u64 * size_of(ik) as u64)? {
        return Err(truncated(e, i, Location::Byte(off)));
    }
    Ok(())
}

/// Parses one ascii scalar into the value the binary encoding would hold.
fn parse_scalar(kind: ScalarKind, tok: &[u8]) -> Option<f64> {
    let s = token_str(tok)?;
    match kind {
        ScalarKind::F32 => s.parse::<f32>().ok().map(f64::from),
        ScalarKind::F64 => s.parse::<f64>().ok(),
        k => {
            let v: i64 = s.parse().ok()?;
            let (lo, hi) = int_range(k)?;
            (lo..=hi).contains(&v).then_some(v as f64)
        }
    }
}

fn read_ascii_body<R: Read>(input: &mut Input<R>, plan: &Plan, b: &mut Builder) -> Result<(), MeshIoError> {
    for e in &plan.elems {
        for i in 0..e.count {
            // Blank lines between records are tolerated.
            let (no, line) = loop {
                match input.next_line(MAX_BODY_LINE)? {
                    None => return Err(truncated(e, i, Location::Line(input.line() + 1))),
                    Some((_, l)) if l.trim_ascii().is_empty() => continue,
                    Some(x) => break x,
                }
            };
            let loc = Location::Line(no);
            let syntax = |message: String| MeshIoError::Syntax {
                format: F,
                location: loc,
                message,
            };
            let mut toks = tokens(line);
            let mut p = [0.0f64; 3];
            if e.role == Role::Face {
                b.face_index = i;
            }
            for f in &e.props {
                let Some(tok) = toks.next() else {
                    return Err(syntax(format!("{} {i}: fewer values than the header declares", e.name)));
                };
                match f.count {
                    None => {
                        let v = parse_scalar(f.kind, tok)
                            .ok_or_else(|| syntax(format!("{} {i}: '{}' is not a valid {:?}", e.name, excerpt(tok), f.kind)))?;
                        match f.slot {
                            Slot::X => p[0] = v,
                            Slot::Y => p[1] = v,
                            Slot::Z => p[2] = v,
                            Slot::Prop(j) => b.props[j].push(v),
                            Slot::FaceIndices | Slot::Skip => {}
                        }
                    }
                    Some(ck) => {
                        let k = parse_scalar(ck, tok)
                            .ok_or_else(|| syntax(format!("{} {i}: '{}' is not a valid list length", e.name, excerpt(tok))))?
                            as i64;
                        if f.slot == Slot::FaceIndices {
                            if k < 3 {
                                return Err(MeshIoError::FaceTooSmall {
                                    format: F,
                                    face: i,
                                    count: k,
                                    location: loc,
                                });
                            }
                            b.check_polygon(k as u64)?;
                            b.poly.clear();
                        } else if k < 0 {
                            return Err(syntax(format!("{} {i}: negative list length {k}", e.name)));
                        }
                        for _ in 0..k {
                            let Some(tok) = toks.next() else {
                                return Err(syntax(format!("{} {i}: the list has fewer than {k} values", e.name)));
                            };
                            let v = parse_scalar(f.kind, tok)
                                .ok_or_else(|| syntax(format!("{} {i}: '{}' is not a valid {:?}", e.name, excerpt(tok), f.kind)))?;
                            if f.slot == Slot::FaceIndices {
                                let idx = b.check_index(v as i64, || loc)?;
                                b.poly.push(idx);
                            }
                        }
                        if f.slot == Slot::FaceIndices {
                            b.emit_polygon()?;
                        }
                    }
                }
            }
            if let Some(tok) = toks.next() {
                return Err(syntax(format!("{} {i}: unexpected extra value '{}'", e.name, excerpt(tok))));
            }
            if e.role == Role::Vertex {
                b.push_vertex(p, i, || loc)?;
            }
        }
    }
    while let Some((no, line)) = input.next_line(MAX_BODY_LINE)? {
        if !line.trim_ascii().is_empty() {
            return Err(MeshIoError::CountMismatch {
                format: F,
                location: Location::Line(no),
                message: "data continues after the last declared element".into(),
            });
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// Writer
// ---------------------------------------------------------------------------------------

fn valid_ident(name: &str) -> bool {
    let mut chars = name.chars();
    matches!(chars.next(), Some(c) if c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
}

/// Writes `mesh` as PLY with the given encoding. Deterministic.
pub fn write<W: Write>(mesh: &Mesh, out: &mut W, encoding: PlyEncoding) -> Result<(), MeshIoError> {
    check_writable(mesh, F)?;
    let bad = |message: String| MeshIoError::Unwritable { format: F, message };
    let mut names: Vec<&str> = vec!["x", "y", "z"];
    for p in &mesh.vertex_props {
        if !valid_ident(&p.name) {
            return Err(bad(format!("vertex property name '{}' is not a valid PLY name", p.name)));
        }
        if names.contains(&p.name.as_str()) {
            return Err(bad(format!("vertex property '{}' appears twice", p.name)));
        }
        names.push(&p.name);
        if let Some((lo, hi)) = int_range(p.kind)
            && let Some((i, v)) = p
                .values
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.fract() == 0.0 && **v >= lo as f64 && **v <= hi as f64))
        {
            return Err(bad(format!("property '{}' of vertex {i} is {v}, not a {:?}", p.name, p.kind)));
        }
    }
    // `float` when that is lossless, or when the mesh came from a `float` file: vertices
    // added since (a fill's) are then rounded to f32 as the originals were, instead of the
    // whole file doubling in size for their digits. Values past f32's range stay `double`.
    let from_float =
        mesh.coordinates == Some(ScalarKind::F32) && mesh.positions.iter().all(|p| p.iter().all(|c| c.abs() <= f32::MAX as f64));
    let pos_kind = if from_float
        || mesh
            .positions
            .iter()
            .all(|p| p.iter().all(|&c| (c as f32 as f64).to_bits() == c.to_bits()))
    {
        ScalarKind::F32
    } else {
        ScalarKind::F64
    };
    let idx_kind = if mesh.positions.len() <= i32::MAX as usize {
        ScalarKind::I32
    } else {
        ScalarKind::U32
    };

    let mut header = Header::new();
    header.encoding = match encoding {
        PlyEncoding::Ascii => Encoding::Ascii,
        PlyEncoding::BinaryLittleEndian => Encoding::BinaryLittleEndian,
        PlyEncoding::BinaryBigEndian => Encoding::BinaryBigEndian,
    };
    header.version = Version { major: 1, minor: 0 };
    header.comments.push("written by meshmend".into());
    let mut vertex = ElementDef::new("vertex".into());
    vertex.count = mesh.positions.len();
    for n in ["x", "y", "z"] {
        vertex
            .properties
            .add(PropertyDef::new(n.into(), PropertyType::Scalar(scalar_of(pos_kind))));
    }
    for p in &mesh.vertex_props {
        vertex
            .properties
            .add(PropertyDef::new(p.name.clone(), PropertyType::Scalar(scalar_of(p.kind))));
    }
    header.elements.add(vertex);
    let mut face = ElementDef::new("face".into());
    face.count = mesh.faces.len();
    face.properties.add(PropertyDef::new(
        "vertex_indices".into(),
        PropertyType::List(ScalarType::UChar, scalar_of(idx_kind)),
    ));
    header.elements.add(face);
    Writer::<DefaultElement>::new()
        .write_header(out, &header)
        .map_err(MeshIoError::Io)?;

    let mut buf: Vec<u8> = Vec::with_capacity(1 << 20);
    match encoding {
        PlyEncoding::Ascii => write_ascii_body(mesh, out, &mut buf, pos_kind)?,
        PlyEncoding::BinaryLittleEndian => write_binary_body::<W, false>(mesh, out, &mut buf, pos_kind, idx_kind)?,
        PlyEncoding::BinaryBigEndian => write_binary_body::<W, true>(mesh, out, &mut buf, pos_kind, idx_kind)?,
    }
    out.write_all(&buf)?;
    Ok(())
}

#[inline(always)]
fn encode<const BIG: bool>(buf: &mut Vec<u8>, k: ScalarKind, v: f64) {
    macro_rules! put {
        ($x:expr) => {
            if BIG {
                buf.extend_from_slice(&$x.to_be_bytes())
            } else {
                buf.extend_from_slice(&$x.to_le_bytes())
            }
        };
    }
    // Integer values were checked to be integral and in range before writing.
    match k {
        ScalarKind::I8 => put!(v as i8),
        ScalarKind::U8 => put!(v as u8),
        ScalarKind::I16 => put!(v as i16),
        ScalarKind::U16 => put!(v as u16),
        ScalarKind::I32 => put!(v as i32),
        ScalarKind::U32 => put!(v as u32),
        ScalarKind::F32 => put!(v as f32),
        ScalarKind::F64 => put!(v),
    }
}

fn write_binary_body<W: Write, const BIG: bool>(
    mesh: &Mesh,
    out: &mut W,
    buf: &mut Vec<u8>,
    pos_kind: ScalarKind,
    idx_kind: ScalarKind,
) -> Result<(), MeshIoError> {
    for (i, p) in mesh.positions.iter().enumerate() {
        for &c in p.iter() {
            encode::<BIG>(buf, pos_kind, c);
        }
        for prop in &mesh.vertex_props {
            encode::<BIG>(buf, prop.kind, prop.values[i]);
        }
        if buf.len() >= 1 << 20 {
            out.write_all(buf)?;
            buf.clear();
        }
    }
    for f in &mesh.faces {
        buf.push(3);
        for &v in f {
            encode::<BIG>(buf, idx_kind, v as f64);
        }
        if buf.len() >= 1 << 20 {
            out.write_all(buf)?;
            buf.clear();
        }
    }
    Ok(())
}

/// Text for one value of kind `k`: shortest round-trip float, or the integer.
#[inline]
pub(crate) fn push_value(buf: &mut Vec<u8>, k: ScalarKind, v: f64) {
    use std::io::Write as _;
    match k {
        ScalarKind::F32 => {
            let _ = write!(buf, "{}", v as f32);
        }
        ScalarKind::F64 => push_f64(buf, v),
        _ => {
            let _ = write!(buf, "{}", v as i64);
        }
    }
}

fn write_ascii_body<W: Write>(mesh: &Mesh, out: &mut W, buf: &mut Vec<u8>, pos_kind: ScalarKind) -> Result<(), MeshIoError> {
    use std::io::Write as _;
    for (i, p) in mesh.positions.iter().enumerate() {
        for (j, &c) in p.iter().enumerate() {
            if j > 0 {
                buf.push(b' ');
            }
            push_value(buf, pos_kind, c);
        }
        for prop in &mesh.vertex_props {
            buf.push(b' ');
            push_value(buf, prop.kind, prop.values[i]);
        }
        buf.push(b'\n');
        if buf.len() >= 1 << 20 {
            out.write_all(buf)?;
            buf.clear();
        }
    }
    for f in &mesh.faces {
        let _ = writeln!(buf, "3 {} {} {}", f[0], f[1], f[2]);
        if buf.len() >= 1 << 20 {
            out.write_all(buf)?;
            buf.clear();
        }
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------
// The generic ply-rs-bw payload path, kept for comparison (benchmark) and differential tests
// ---------------------------------------------------------------------------------------

#[derive(Default)]
struct GenericVertex([f64; 3]);

impl PropertyAccess for GenericVertex {
    fn new() -> Self {
        Self::default()
    }
    fn set_property(&mut self, name: &str, p: ply_rs_bw::ply::Property) -> PropertyAccessResult {
        use ply_rs_bw::ply::Property as P;
        let i = match name {
            "x" => 0,
            "y" => 1,
            "z" => 2,
            _ => return PropertyAccessResult::Ignored,
        };
        self.0[i] = match p {
            P::Char(v) => v.into(),
            P::UChar(v) => v.into(),
            P::Short(v) => v.into(),
            P::UShort(v) => v.into(),
            P::Int(v) => v.into(),
            P::UInt(v) => v.into(),
            P::Float(v) => v.into(),
            P::Double(v) => v,
            _ => return PropertyAccessResult::UnsupportedType,
        };
        PropertyAccessResult::Set
    }
}

#[derive(Default)]
struct GenericFace(Option<Vec<u32>>);

impl PropertyAccess for GenericFace {
    fn new() -> Self {
        Self::default()
    }
    // `set_property` catches every list type (the per-type setters all default to it), so
    // no count/index type combination is silently ignored.
    fn set_property(&mut self, name: &str, p: ply_rs_bw::ply::Property) -> PropertyAccessResult {
        if name != "vertex_indices" && name != "vertex_index" {
            return PropertyAccessResult::Ignored;
        }
        match p.to_u32_list() {
            Some(l) => {
                self.0 = Some(l);
                PropertyAccessResult::Set
            }
            None => PropertyAccessResult::UnsupportedType,
        }
    }
}

/// Reads positions and faces (no extra properties) through ply-rs-bw's generic
/// `PropertyAccess` payload reader. Not used by meshmend's readers: it exists to measure the
/// decision documented at the top of this module and to cross-check the fast reader.
#[doc(hidden)]
pub fn read_with_ply_rs_payload<R: Read>(reader: R) -> Result<Mesh, MeshIoError> {
    let mut reader = Reader::new(std::io::BufReader::new(reader));
    let perr = |e: ply_rs_bw::parser::ParseError| MeshIoError::Parse(e.to_string());
    let header = Parser::<GenericVertex>::new().read_header(&mut reader).map_err(perr)?;
    let mut mesh = Mesh::default();
    for (name, def) in &header.elements {
        match name.as_str() {
            "vertex" => {
                let vs = Parser::<GenericVertex>::new()
                    .read_payload_for_element(&mut reader, def, &header)
                    .map_err(perr)?;
                mesh.positions = vs.into_iter().map(|v| Vec3::new(v.0[0], v.0[1], v.0[2])).collect();
            }
            "face" => {
                let fs = Parser::<GenericFace>::new()
                    .read_payload_for_element(&mut reader, def, &header)
                    .map_err(perr)?;
                for f in fs {
                    let l = f.0.ok_or_else(|| MeshIoError::Parse("face without vertex_indices".into()))?;
                    if l.len() < 3 {
                        return Err(MeshIoError::Parse("face with fewer than 3 corners".into()));
                    }
                    for i in 1..l.len() - 1 {
                        mesh.faces.push([l[0], l[i], l[i + 1]]);
                    }
                }
            }
            _ => {
                Parser::<DefaultElement>::new()
                    .read_payload_for_element(&mut reader, def, &header)
                    .map_err(perr)?;
            }
        }
    }
    Ok(mesh)
}
