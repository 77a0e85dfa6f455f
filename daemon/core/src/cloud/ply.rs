//! PLY: ASCII and binary (little/big endian) readers; the writer is in `ply_write`.
//!
//! Only the `vertex` element is kept; other elements (faces, edges, camera)
//! are skipped by their declared layout so a vertex element after them is
//! still found. Vertex properties other than position, colour and normal are
//! kept as named attributes; list properties are skipped.

use super::{Attribute, CloudError, Location, MAX_CLOUD_POINTS, PointCloud, ScalarKind};
use std::path::Path;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Ascii,
    BinaryLe,
    BinaryBe,
}

#[derive(Debug, Clone)]
enum Property {
    Scalar { name: String, kind: ScalarKind },
    List { count: ScalarKind, item: ScalarKind },
}

#[derive(Debug, Clone)]
struct Element {
    name: String,
    count: usize,
    properties: Vec<Property>,
    /// Header line that declared the element, for error messages.
    line: usize,
}

fn kind_from(name: &str) -> Option<ScalarKind> {
    Some(match name {
        "char" | "int8" => ScalarKind::I8,
        "uchar" | "uint8" => ScalarKind::U8,
        "short" | "int16" => ScalarKind::I16,
        "ushort" | "uint16" => ScalarKind::U16,
        "int" | "int32" => ScalarKind::I32,
        "uint" | "uint32" => ScalarKind::U32,
        "float" | "float32" => ScalarKind::F32,
        "double" | "float64" => ScalarKind::F64,
        _ => return None,
    })
}

/// Reads a PLY file.
pub fn read_ply(path: &Path) -> Result<PointCloud, CloudError> {
    let bytes = std::fs::read(path).map_err(|e| CloudError::io(path, e))?;
    read_ply_bytes(path, &bytes)
}

struct Header {
    encoding: Encoding,
    elements: Vec<Element>,
    /// Byte offset of the first body byte.
    body: usize,
    /// Number of header lines, so ASCII body lines are numbered as in the file.
    lines: usize,
}

fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header, CloudError> {
    parse_header_of(path, bytes, bytes.len())
}

/// The most header bytes [`ply_point_count`] reads: far more than any
/// real header's few hundred, and never the body of a large model.
const MAX_HEADER_BYTES: u64 = 1 << 20;

/// The vertex count a PLY header declares, checked as a full read checks it
/// (counts against the file's length, x/y/z present), reading only the header.
pub fn ply_point_count(path: &Path) -> Result<u64, CloudError> {
    use std::io::Read;
    let file = std::fs::File::open(path).map_err(|e| CloudError::io(path, e))?;
    let file_len = file.metadata().map_err(|e| CloudError::io(path, e))?.len();
    let mut head = Vec::new();
    file.take(MAX_HEADER_BYTES).read_to_end(&mut head).map_err(|e| CloudError::io(path, e))?;
    let file_len = usize::try_from(file_len).unwrap_or(usize::MAX);
    let header = parse_header_of(path, &head, file_len)?;
    let Some(vertex) = header.elements.iter().find(|e| e.name == "vertex") else {
        return Err(CloudError::parse(path, Location::Line(header.lines), "no vertex element"));
    };
    plan(path, vertex)?;
    Ok(vertex.count as u64)
}

/// The header at the start of `bytes`, its counts checked against a file
/// of `file_len` bytes (`bytes` may hold only the file's first part).
fn parse_header_of(path: &Path, bytes: &[u8], file_len: usize) -> Result<Header, CloudError> {
    let mut pos = 0usize;
    let mut line_no = 0usize;
    let mut encoding = None;
    let mut elements: Vec<Element> = Vec::new();
    loop {
        let rest = bytes.get(pos..).unwrap_or(&[]);
        let Some(nl) = memchr::memchr(b'\n', rest) else {
            return Err(CloudError::parse(
                path,
                Location::Line(line_no + 1),
                "header has no end_header line",
            ));
        };
        line_no += 1;
        let raw = rest.get(..nl).unwrap_or(&[]);
        pos += nl + 1;
        let at = Location::Line(line_no);
        let text = std::str::from_utf8(raw)
            .map_err(|_| CloudError::parse(path, at, "header line is not text"))?
            .trim_end_matches('\r');
        let mut words = text.split_ascii_whitespace();
        let first = words.next().unwrap_or("");
        if line_no == 1 {
            if first != "ply" {
                return Err(CloudError::parse(
                    path,
                    at,
                    "not a PLY file (first line must be `ply`)",
                ));
            }
            continue;
        }
        match first {
            "format" => {
                encoding = Some(match words.next() {
                    Some("ascii") => Encoding::Ascii,
                    Some("binary_little_endian") => Encoding::BinaryLe,
                    Some("binary_big_endian") => Encoding::BinaryBe,
                    other => {
                        return Err(CloudError::parse(
                            path,
                            at,
                            format!("unknown PLY format {:?}", other.unwrap_or("")),
                        ));
                    }
                })
            }
            "comment" | "obj_info" | "" => {}
            "element" => {
                let name = words.next().unwrap_or("").to_string();
                let count = words
                    .next()
                    .and_then(|c| c.parse::<usize>().ok())
                    .ok_or_else(|| CloudError::parse(path, at, "element without a valid count"))?;
                elements.push(Element { name, count, properties: Vec::new(), line: line_no });
            }
            "property" => {
                let Some(element) = elements.last_mut() else {
                    return Err(CloudError::parse(path, at, "property before any element"));
                };
                let ty = words.next().unwrap_or("");
                if ty == "list" {
                    let count = words.next().and_then(kind_from);
                    let item = words.next().and_then(kind_from);
                    let (Some(count), Some(item)) = (count, item) else {
                        return Err(CloudError::parse(
                            path,
                            at,
                            "list property with unknown types",
                        ));
                    };
                    if matches!(count, ScalarKind::F32 | ScalarKind::F64) {
                        return Err(CloudError::parse(
                            path,
                            at,
                            "list count must be an integer type",
                        ));
                    }
                    element.properties.push(Property::List { count, item });
                } else {
                    let kind = kind_from(ty).ok_or_else(|| {
                        CloudError::parse(path, at, format!("unknown property type {ty:?}"))
                    })?;
                    let name = words
                        .next()
                        .ok_or_else(|| CloudError::parse(path, at, "property without a name"))?;
                    element.properties.push(Property::Scalar { name: name.to_string(), kind });
                }
            }
            "end_header" => break,
            other => {
                return Err(CloudError::parse(
                    path,
                    at,
                    format!("unexpected header keyword {other:?}"),
                ));
            }
        }
    }
    let encoding = encoding
        .ok_or_else(|| CloudError::parse(path, Location::Line(2), "header has no format line"))?;
    let header = Header { encoding, elements, body: pos, lines: line_no };
    check_counts(path, &header, file_len)?;
    Ok(header)
}

impl Element {
    /// The fewest body bytes one item can take: its scalars and its lists'
    /// counts in binary; in ASCII one digit and a line end if it has any
    /// property at all. An item with no properties takes none.
    fn min_item_bytes(&self, encoding: Encoding) -> usize {
        if self.properties.is_empty() {
            return 0;
        }
        match encoding {
            Encoding::Ascii => 2,
            Encoding::BinaryLe | Encoding::BinaryBe => self
                .properties
                .iter()
                .map(|p| match p {
                    Property::Scalar { kind, .. } => kind.size(),
                    Property::List { count, .. } => count.size(),
                })
                .sum(),
        }
    }
}

/// Refuses element counts the body cannot hold before anything is sized
/// by them: a header is free to claim 10^12 vertices in a 200-byte file.
fn check_counts(path: &Path, header: &Header, file_len: usize) -> Result<(), CloudError> {
    // The last ASCII line may lack its line end.
    let slack = usize::from(header.encoding == Encoding::Ascii);
    let body = file_len.saturating_sub(header.body) + slack;
    let mut needed = 0usize;
    for element in &header.elements {
        let at = Location::Line(element.line);
        if element.name == "vertex" && element.count as u64 > MAX_CLOUD_POINTS {
            return Err(CloudError::parse(
                path,
                at,
                format!(
                    "element vertex claims {} points, more than the {MAX_CLOUD_POINTS} seafuse reads",
                    element.count
                ),
            ));
        }
        let min = element.min_item_bytes(header.encoding);
        let total = min.checked_mul(element.count).and_then(|n| n.checked_add(needed));
        match total {
            Some(total) if total <= body => needed = total,
            _ => {
                let left = body - slack - needed.min(body - slack);
                let fit = left / min.max(1);
                let reason = format!(
                    "file ends inside element {} (item {fit} of {}): {} items of at least \
                     {min} bytes each do not fit the {} bytes after the header",
                    element.name,
                    element.count,
                    element.count,
                    body - slack
                );
                // Binary: where the first missing item would start; ASCII
                // lines have no fixed place, so the element's header line.
                let at = match header.encoding {
                    Encoding::Ascii => at,
                    _ => Location::Offset((header.body + needed + fit * min) as u64),
                };
                return Err(CloudError::parse(path, at, reason));
            }
        }
    }
    Ok(())
}

/// What each vertex property becomes in the cloud.
#[derive(Debug, Clone, Copy)]
enum Role {
    Pos(usize),
    Colour(usize),
    Normal(usize),
    Attribute(usize),
    Skip,
}

struct Plan {
    roles: Vec<Role>,
    attributes: Vec<Attribute>,
    has_colour: bool,
    has_normal: bool,
}

fn plan(path: &Path, element: &Element) -> Result<Plan, CloudError> {
    let mut roles = Vec::new();
    let mut attributes = Vec::new();
    let mut seen_pos = [false; 3];
    let mut seen_col = [false; 3];
    let mut seen_nrm = [false; 3];
    for p in &element.properties {
        let role = match p {
            Property::List { .. } => Role::Skip,
            Property::Scalar { name, kind } => match name.as_str() {
                "x" => Role::Pos(0),
                "y" => Role::Pos(1),
                "z" => Role::Pos(2),
                "red" | "r" | "diffuse_red" => Role::Colour(0),
                "green" | "g" | "diffuse_green" => Role::Colour(1),
                "blue" | "b" | "diffuse_blue" => Role::Colour(2),
                "nx" | "normal_x" => Role::Normal(0),
                "ny" | "normal_y" => Role::Normal(1),
                "nz" | "normal_z" => Role::Normal(2),
                "alpha" | "diffuse_alpha" => Role::Skip,
                _ => {
                    attributes.push(Attribute {
                        name: name.clone(),
                        kind: *kind,
                        values: Vec::with_capacity(element.count),
                    });
                    Role::Attribute(attributes.len() - 1)
                }
            },
        };
        match role {
            Role::Pos(k) => seen_pos[k] = true,
            Role::Colour(k) => seen_col[k] = true,
            Role::Normal(k) => seen_nrm[k] = true,
            _ => {}
        }
        roles.push(role);
    }
    if seen_pos != [true; 3] {
        return Err(CloudError::parse(
            path,
            Location::Line(element.line),
            "vertex element lacks x, y or z",
        ));
    }
    Ok(Plan {
        roles,
        attributes,
        has_colour: seen_col == [true; 3],
        has_normal: seen_nrm == [true; 3],
    })
}

#[inline]
fn read_scalar(b: &[u8], kind: ScalarKind, le: bool) -> Option<f64> {
    macro_rules! rd {
        ($t:ty, $n:expr) => {{
            let a: [u8; $n] = b.get(..$n)?.try_into().ok()?;
            if le { <$t>::from_le_bytes(a) as f64 } else { <$t>::from_be_bytes(a) as f64 }
        }};
    }
    Some(match kind {
        ScalarKind::U8 => *b.first()? as f64,
        ScalarKind::I8 => *b.first()? as i8 as f64,
        ScalarKind::U16 => rd!(u16, 2),
        ScalarKind::I16 => rd!(i16, 2),
        ScalarKind::U32 => rd!(u32, 4),
        ScalarKind::I32 => rd!(i32, 4),
        ScalarKind::F32 => rd!(f32, 4),
        ScalarKind::F64 => rd!(f64, 8),
    })
}

fn colour_byte(v: f64, kind: ScalarKind) -> u8 {
    // Float colours are 0..1 by convention; integer ones 0..255.
    let v = if matches!(kind, ScalarKind::F32 | ScalarKind::F64) { v * 255.0 } else { v };
    v.round().clamp(0.0, 255.0) as u8
}

struct Sink {
    positions: Vec<[f64; 3]>,
    colours: Vec<[u8; 3]>,
    normals: Vec<[f32; 3]>,
    plan: Plan,
}

impl Sink {
    fn new(plan: Plan, n: usize) -> Self {
        Sink {
            positions: Vec::with_capacity(n),
            colours: if plan.has_colour { Vec::with_capacity(n) } else { Vec::new() },
            normals: if plan.has_normal { Vec::with_capacity(n) } else { Vec::new() },
            plan,
        }
    }

    #[inline]
    fn push(&mut self, values: &[(f64, ScalarKind)]) {
        let mut p = [0.0f64; 3];
        let mut c = [0u8; 3];
        let mut n = [0.0f32; 3];
        for (role, &(v, kind)) in self.plan.roles.iter().zip(values) {
            match *role {
                Role::Pos(k) => p[k] = v,
                Role::Colour(k) => c[k] = colour_byte(v, kind),
                Role::Normal(k) => n[k] = v as f32,
                Role::Attribute(i) => {
                    if let Some(a) = self.plan.attributes.get_mut(i) {
                        a.values.push(v);
                    }
                }
                Role::Skip => {}
            }
        }
        self.positions.push(p);
        if self.plan.has_colour {
            self.colours.push(c);
        }
        if self.plan.has_normal {
            self.normals.push(n);
        }
    }

    fn finish(self) -> PointCloud {
        PointCloud {
            positions: self.positions,
            colours: self.plan.has_colour.then_some(self.colours),
            normals: self.plan.has_normal.then_some(self.normals),
            attributes: self.plan.attributes,
        }
    }
}

/// Reads PLY from bytes already in memory; `path` is only used in errors.
pub fn read_ply_bytes(path: &Path, bytes: &[u8]) -> Result<PointCloud, CloudError> {
    let header = parse_header(path, bytes)?;
    let Some(vertex_index) = header.elements.iter().position(|e| e.name == "vertex") else {
        return Err(CloudError::parse(path, Location::Line(header.lines), "no vertex element"));
    };
    match header.encoding {
        Encoding::Ascii => read_ascii(path, bytes, &header, vertex_index),
        Encoding::BinaryLe => read_binary(path, bytes, &header, vertex_index, true),
        Encoding::BinaryBe => read_binary(path, bytes, &header, vertex_index, false),
    }
}

fn read_binary(
    path: &Path,
    bytes: &[u8],
    header: &Header,
    vertex_index: usize,
    le: bool,
) -> Result<PointCloud, CloudError> {
    let mut pos = header.body;
    let truncated = |pos: usize, what: &str| {
        CloudError::parse(path, Location::Offset(pos as u64), format!("file ends inside {what}"))
    };
    for element in header.elements.iter().take(vertex_index) {
        pos = skip_binary_element(path, bytes, pos, element, le)?;
    }
    let Some(element) = header.elements.get(vertex_index) else {
        return Err(CloudError::parse(path, Location::Line(header.lines), "no vertex element"));
    };
    let plan = plan(path, element)?;
    let fixed: Option<Vec<(usize, ScalarKind)>> = {
        let mut off = 0usize;
        let mut v = Vec::new();
        let mut ok = true;
        for p in &element.properties {
            match p {
                Property::Scalar { kind, .. } => {
                    v.push((off, *kind));
                    off += kind.size();
                }
                Property::List { .. } => ok = false,
            }
        }
        ok.then_some(v)
    };
    let mut sink = Sink::new(plan, element.count);
    let mut values: Vec<(f64, ScalarKind)> = Vec::with_capacity(element.properties.len());
    if let Some(layout) = fixed {
        // Every vertex the same size: one bounds check for the whole element.
        let record: usize = layout.last().map(|(o, k)| o + k.size()).unwrap_or(0);
        let total = record.checked_mul(element.count).ok_or_else(|| {
            CloudError::parse(path, Location::Line(element.line), "vertex count too large")
        })?;
        let body = bytes.get(pos..).unwrap_or(&[]);
        if body.len() < total {
            let whole = body.len() / record.max(1);
            return Err(truncated(
                pos + whole * record,
                &format!("vertex {whole} of {}", element.count),
            ));
        }
        if record == 0 {
            return Err(CloudError::parse(
                path,
                Location::Line(element.line),
                "vertex has no properties",
            ));
        }
        for (i, rec) in body.get(..total).unwrap_or(&[]).chunks_exact(record).enumerate() {
            values.clear();
            for &(off, kind) in &layout {
                let v = rec
                    .get(off..)
                    .and_then(|b| read_scalar(b, kind, le))
                    .ok_or_else(|| truncated(pos + i * record + off, "a vertex"))?;
                values.push((v, kind));
            }
            sink.push(&values);
        }
    } else {
        for i in 0..element.count {
            values.clear();
            for p in &element.properties {
                match p {
                    Property::Scalar { kind, .. } => {
                        let v = bytes
                            .get(pos..)
                            .and_then(|b| read_scalar(b, *kind, le))
                            .ok_or_else(|| truncated(pos, &format!("vertex {i}")))?;
                        values.push((v, *kind));
                        pos += kind.size();
                    }
                    Property::List { count, item } => {
                        pos = skip_list(path, bytes, pos, *count, *item, le)?;
                        values.push((0.0, *item));
                    }
                }
            }
            sink.push(&values);
        }
    }
    Ok(sink.finish())
}

fn skip_list(
    path: &Path,
    bytes: &[u8],
    pos: usize,
    count: ScalarKind,
    item: ScalarKind,
    le: bool,
) -> Result<usize, CloudError> {
    let n = bytes.get(pos..).and_then(|b| read_scalar(b, count, le)).ok_or_else(|| {
        CloudError::parse(path, Location::Offset(pos as u64), "file ends inside a list count")
    })?;
    if !(0.0..=1e9).contains(&n) {
        return Err(CloudError::parse(
            path,
            Location::Offset(pos as u64),
            format!("bad list count {n}"),
        ));
    }
    let end = pos + count.size() + n as usize * item.size();
    if end > bytes.len() {
        return Err(CloudError::parse(
            path,
            Location::Offset(pos as u64),
            "file ends inside a list",
        ));
    }
    Ok(end)
}

fn skip_binary_element(
    path: &Path,
    bytes: &[u8],
    mut pos: usize,
    element: &Element,
    le: bool,
) -> Result<usize, CloudError> {
    // Fixed-size items (none at all, for a property-less element) are
    // skipped in one step; the count was checked against the body.
    if element.properties.iter().all(|p| matches!(p, Property::Scalar { .. })) {
        let record: usize = element
            .properties
            .iter()
            .map(|p| match p {
                Property::Scalar { kind, .. } => kind.size(),
                Property::List { count, .. } => count.size(),
            })
            .sum();
        let end = record.checked_mul(element.count).and_then(|n| n.checked_add(pos));
        return match end {
            Some(end) if end <= bytes.len() => Ok(end),
            _ => Err(CloudError::parse(
                path,
                Location::Offset(bytes.len() as u64),
                format!("file ends inside element {}", element.name),
            )),
        };
    }
    for _ in 0..element.count {
        for p in &element.properties {
            match p {
                Property::Scalar { kind, .. } => pos += kind.size(),
                Property::List { count, item } => {
                    pos = skip_list(path, bytes, pos, *count, *item, le)?
                }
            }
            if pos > bytes.len() {
                return Err(CloudError::parse(
                    path,
                    Location::Offset(bytes.len() as u64),
                    format!("file ends inside element {}", element.name),
                ));
            }
        }
    }
    Ok(pos)
}

fn read_ascii(
    path: &Path,
    bytes: &[u8],
    header: &Header,
    vertex_index: usize,
) -> Result<PointCloud, CloudError> {
    let body = bytes.get(header.body..).unwrap_or(&[]);
    let text = std::str::from_utf8(body).map_err(|e| {
        CloudError::parse(
            path,
            Location::Offset((header.body + e.valid_up_to()) as u64),
            "body is not text",
        )
    })?;
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (header.lines + i + 1, l))
        .filter(|(_, l)| !l.trim().is_empty());
    for element in header.elements.iter().take(vertex_index) {
        // Items without properties are blank lines, already passed over.
        let items = if element.properties.is_empty() { 0 } else { element.count };
        for _ in 0..items {
            if lines.next().is_none() {
                return Err(CloudError::parse(
                    path,
                    Location::Line(header.lines),
                    format!("file ends inside element {}", element.name),
                ));
            }
        }
    }
    let Some(element) = header.elements.get(vertex_index) else {
        return Err(CloudError::parse(path, Location::Line(header.lines), "no vertex element"));
    };
    let plan = plan(path, element)?;
    let mut sink = Sink::new(plan, element.count);
    let mut values: Vec<(f64, ScalarKind)> = Vec::with_capacity(element.properties.len());
    let mut last_line = header.lines;
    for i in 0..element.count {
        let Some((line_no, line)) = lines.next() else {
            return Err(CloudError::parse(
                path,
                Location::Line(last_line + 1),
                format!("file ends after {i} of {} vertices", element.count),
            ));
        };
        last_line = line_no;
        let at = Location::Line(line_no);
        let mut words = line.split_ascii_whitespace();
        values.clear();
        for p in &element.properties {
            match p {
                Property::Scalar { name, kind } => {
                    let w = words.next().ok_or_else(|| {
                        CloudError::parse(path, at, format!("missing value for {name}"))
                    })?;
                    let v: f64 = w.parse().map_err(|_| {
                        CloudError::parse(path, at, format!("bad number {w:?} for {name}"))
                    })?;
                    values.push((v, *kind));
                }
                Property::List { item, .. } => {
                    let w = words.next().unwrap_or("");
                    let n: usize = w.parse().map_err(|_| {
                        CloudError::parse(path, at, format!("bad list count {w:?}"))
                    })?;
                    for _ in 0..n {
                        words.next().ok_or_else(|| {
                            CloudError::parse(path, at, "list shorter than its count")
                        })?;
                    }
                    values.push((0.0, *item));
                }
            }
        }
        sink.push(&values);
    }
    Ok(sink.finish())
}
