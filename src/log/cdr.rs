//! CDR (plain XCDR1, what ROS 2 records) decoding and encoding, driven by a parsed
//! [`Schema`], never by per-type code.
//!
//! Wire rules: a 4-byte encapsulation header (`00 01` little endian, `00 00` big endian, two
//! option bytes); each primitive aligned to its own size (8 for 64-bit types) counted from
//! the end of that header; strings as a uint32 length including the NUL, then the bytes and
//! the NUL; sequences as a uint32 count, then the elements (an empty sequence adds no
//! alignment padding); fixed arrays without a count; nested messages inline; a message with
//! no fields as one dummy uint8 (ROS 2 adds `structure_needs_at_least_one_member` when it
//! turns the `.msg` into IDL). `wstring` is a uint32 count of UTF-16 code units, each sent as
//! a 4-byte integer and without a terminator: what rmw_fastrtps (Fast-CDR) writes on Linux;
//! the Python reference reader (`mcap_ros2`) does not implement wstring at all.
//!
//! Decoding is strict where the schema says something (bounds, NUL terminators, UTF-8) and
//! lenient about trailing bytes after the last field. A length read from the payload is
//! checked against the bytes left before anything is allocated for it.

use std::collections::BTreeMap;
use std::sync::Arc;

use super::msgdef::{ArrayKind, Elem, FieldType, MsgDef, Primitive, Schema};
use super::LogError;

/// Size of the encapsulation header that starts every payload.
const HEADER: usize = 4;

/// A decoded message or part of one.
///
/// Integers keep their sign class but not their width; `float32` stays [`Value::F32`] so
/// that its widening to f64 (as the Python reference does) is explicit and exact.
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    Bool(bool),
    /// int8 .. int64.
    Int(i64),
    /// uint8 .. uint64, byte and char.
    UInt(u64),
    F32(f32),
    F64(f64),
    /// string and wstring.
    String(String),
    Array(Vec<Value>),
    Struct(Struct),
}

/// The fields of a decoded message, in schema order. The names are shared with the schema
/// so decoding allocates no name strings.
#[derive(Debug, Clone, PartialEq)]
pub struct Struct {
    names: Arc<[String]>,
    values: Vec<Value>,
}

impl Struct {
    /// A struct from `(name, value)` pairs, e.g. to build a message for [`encode`].
    pub fn new(fields: Vec<(String, Value)>) -> Self {
        let (names, values): (Vec<_>, Vec<_>) = fields.into_iter().unzip();
        Self {
            names: names.into(),
            values,
        }
    }

    /// The value of field `name`.
    pub fn get(&self, name: &str) -> Option<&Value> {
        let i = self.names.iter().position(|n| n == name)?;
        self.values.get(i)
    }

    /// `(name, value)` in schema order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Value)> {
        self.names.iter().map(String::as_str).zip(&self.values)
    }

    pub fn len(&self) -> usize {
        self.values.len()
    }

    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }
}

impl Value {
    /// The value at `path`: field names joined by `.`, array elements as `[i]`, e.g.
    /// `twist.twist.linear.x` or `pose.covariance[35]`.
    pub fn get(&self, path: &str) -> Option<&Value> {
        let mut v = self;
        for seg in parse_path(path)? {
            v = match (seg, v) {
                (Seg::Field(name), Value::Struct(s)) => s.get(name)?,
                (Seg::Index(i), Value::Array(a)) => a.get(i)?,
                _ => return None,
            };
        }
        Some(v)
    }

    /// Any number (and bool, as 0 or 1) as f64.
    pub fn as_f64(&self) -> Option<f64> {
        match *self {
            Value::Bool(b) => Some(f64::from(u8::from(b))),
            Value::Int(i) => Some(i as f64),
            Value::UInt(u) => Some(u as f64),
            Value::F32(f) => Some(f.into()),
            Value::F64(f) => Some(f),
            _ => None,
        }
    }

    pub fn as_i64(&self) -> Option<i64> {
        match *self {
            Value::Int(i) => Some(i),
            Value::UInt(u) => i64::try_from(u).ok(),
            _ => None,
        }
    }

    pub fn as_u64(&self) -> Option<u64> {
        match *self {
            Value::UInt(u) => Some(u),
            Value::Int(i) => u64::try_from(i).ok(),
            _ => None,
        }
    }

    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }

    pub fn as_array(&self) -> Option<&[Value]> {
        match self {
            Value::Array(a) => Some(a),
            _ => None,
        }
    }

    pub fn as_struct(&self) -> Option<&Struct> {
        match self {
            Value::Struct(s) => Some(s),
            _ => None,
        }
    }

    /// The JSON shape the Python reference tools print: objects for messages, integers for
    /// bytes and chars, float32 widened exactly to f64. NaN and infinities, which JSON cannot
    /// hold, become `null`.
    pub fn to_json(&self) -> serde_json::Value {
        use serde_json::Value as J;
        match self {
            Value::Bool(b) => J::Bool(*b),
            Value::Int(i) => J::from(*i),
            Value::UInt(u) => J::from(*u),
            Value::F32(f) => J::from(f64::from(*f)),
            Value::F64(f) => J::from(*f),
            Value::String(s) => J::String(s.clone()),
            Value::Array(a) => J::Array(a.iter().map(Value::to_json).collect()),
            Value::Struct(s) => J::Object(
                s.iter()
                    .map(|(k, v)| (k.to_string(), v.to_json()))
                    .collect(),
            ),
        }
    }

    fn kind(&self) -> &'static str {
        match self {
            Value::Bool(_) => "a bool",
            Value::Int(_) | Value::UInt(_) => "an integer",
            Value::F32(_) | Value::F64(_) => "a float",
            Value::String(_) => "a string",
            Value::Array(_) => "an array",
            Value::Struct(_) => "a struct",
        }
    }
}

/// One step of a field path.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Seg<'a> {
    Field(&'a str),
    Index(usize),
}

/// Splits `a.b[2].c` into steps; `None` if malformed.
fn parse_path(path: &str) -> Option<Vec<Seg<'_>>> {
    let mut segs = Vec::new();
    for (k, part) in path.split('.').enumerate() {
        let (name, mut rest) = part.split_at(part.find('[').unwrap_or(part.len()));
        if !name.is_empty() {
            segs.push(Seg::Field(name));
        } else if k > 0 || rest.is_empty() {
            return None;
        }
        while let Some(r) = rest.strip_prefix('[') {
            let (index, after) = r.split_once(']')?;
            segs.push(Seg::Index(index.parse().ok()?));
            rest = after;
        }
        if !rest.is_empty() {
            return None;
        }
    }
    Some(segs)
}

/// Where and why decoding failed; the field path is collected while unwinding, so the
/// success path pays nothing for it.
#[derive(Debug)]
struct Fail {
    offset: usize,
    msg: String,
    /// Path steps, innermost first.
    path: Vec<String>,
}

type Res<T> = Result<T, Box<Fail>>;

impl Fail {
    fn at(offset: usize, msg: String) -> Box<Self> {
        Box::new(Self {
            offset,
            msg,
            path: Vec::new(),
        })
    }

    fn field(mut self: Box<Self>, name: &str) -> Box<Self> {
        self.path.push(format!(".{name}"));
        self
    }

    fn index(mut self: Box<Self>, i: usize) -> Box<Self> {
        self.path.push(format!("[{i}]"));
        self
    }

    fn into_error(self, schema: &Schema) -> LogError {
        let field: String = self.path.iter().rev().map(String::as_str).collect();
        let field = match field.strip_prefix('.').unwrap_or(&field) {
            "" => "(CDR header)".to_string(),
            f => f.to_string(),
        };
        LogError::Decode {
            type_name: schema.root().full_name(),
            field,
            offset: self.offset,
            msg: self.msg,
        }
    }
}

/// A position in a payload; `pos` counts from the end of the encapsulation header, which is
/// where CDR alignment is counted from.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
    le: bool,
}

impl<'a> Reader<'a> {
    fn new(payload: &'a [u8]) -> Res<Self> {
        match payload {
            [0, kind @ (0 | 1), _, _, body @ ..] => Ok(Self {
                buf: body,
                pos: 0,
                le: *kind == 1,
            }),
            [a, b, _, _, ..] => Err(Fail::at(
                0,
                format!(
                    "unsupported encapsulation {a:02x} {b:02x}: only plain CDR, \
                     00 01 (little endian) or 00 00 (big endian)"
                ),
            )),
            _ => Err(Fail::at(
                0,
                format!(
                    "payload of {} bytes is shorter than the 4-byte CDR header",
                    payload.len()
                ),
            )),
        }
    }

    /// Offset in the whole payload, header included, for error messages.
    fn offset(&self) -> usize {
        self.pos + HEADER
    }

    fn remaining(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }

    #[inline]
    fn align(&mut self, n: usize) {
        self.pos = self.pos.next_multiple_of(n);
    }

    #[inline]
    fn take(&mut self, n: usize) -> Res<&'a [u8]> {
        let end = self.pos.checked_add(n);
        match end.and_then(|end| self.buf.get(self.pos..end).map(|s| (s, end))) {
            Some((s, end)) => {
                self.pos = end;
                Ok(s)
            }
            None => Err(Fail::at(
                self.offset(),
                format!("needs {n} bytes, only {} left", self.remaining()),
            )),
        }
    }

    #[inline]
    fn prim(&mut self, p: Primitive) -> Res<&'a [u8]> {
        self.align(p.size());
        self.take(p.size())
    }

    fn u32(&mut self) -> Res<u32> {
        let b = self.prim(Primitive::UInt32)?;
        Ok(u32_of(b, self.le))
    }

    /// A sequence count, checked against the bound and against the bytes left (each element
    /// takes at least `min_size` bytes), so nothing is allocated for an absurd count.
    fn count(&mut self, bound: Option<usize>, min_size: usize) -> Res<usize> {
        let at = self.offset();
        let n = self.u32()? as usize;
        if let Some(b) = bound.filter(|b| n > *b) {
            return Err(Fail::at(
                at,
                format!("sequence of {n} elements exceeds its bound {b}"),
            ));
        }
        self.check_fits(n, min_size, at)?;
        Ok(n)
    }

    fn check_fits(&self, n: usize, min_size: usize, at: usize) -> Res<()> {
        if n.saturating_mul(min_size) > self.remaining() {
            return Err(Fail::at(
                at,
                format!(
                    "{n} elements of at least {min_size} bytes cannot fit in the {} bytes left",
                    self.remaining()
                ),
            ));
        }
        Ok(())
    }

    fn string(&mut self, bound: Option<usize>) -> Res<String> {
        let len = self.u32()? as usize;
        if len == 0 {
            // Some serializers write an empty string as length 0, without the NUL.
            return Ok(String::new());
        }
        let at = self.offset();
        let bytes = self.take(len)?;
        let (text, nul) = bytes.split_at(len - 1);
        if nul != [0] {
            return Err(Fail::at(
                at + len - 1,
                "string is not NUL-terminated".into(),
            ));
        }
        if let Some(b) = bound.filter(|b| text.len() > *b) {
            return Err(Fail::at(
                at,
                format!("string of {} bytes exceeds its bound {b}", text.len()),
            ));
        }
        match std::str::from_utf8(text) {
            Ok(s) => Ok(s.to_owned()),
            Err(e) => Err(Fail::at(
                at + e.valid_up_to(),
                "invalid UTF-8 in string".into(),
            )),
        }
    }

    fn wstring(&mut self, bound: Option<usize>) -> Res<String> {
        let at = self.offset();
        let n = self.count(bound, 4)?;
        let bytes = self.take(n * 4)?;
        let mut units = Vec::with_capacity(n);
        for c in bytes.chunks_exact(4) {
            let v = u32_of(c, self.le);
            match (u16::try_from(v), char::from_u32(v)) {
                (Ok(u), _) => units.push(u),
                (Err(_), Some(ch)) => units.extend_from_slice(ch.encode_utf16(&mut [0; 2])),
                (Err(_), None) => {
                    return Err(Fail::at(at, format!("invalid character {v:#x} in wstring")))
                }
            }
        }
        String::from_utf16(&units).map_err(|_| Fail::at(at, "invalid UTF-16 in wstring".into()))
    }
}

/// The first `N` bytes of `b` (callers pass slices of exactly the primitive's size).
#[inline]
fn arr<const N: usize>(b: &[u8]) -> [u8; N] {
    let mut a = [0; N];
    a.copy_from_slice(&b[..N]);
    a
}

#[inline]
fn u32_of(b: &[u8], le: bool) -> u32 {
    if le {
        u32::from_le_bytes(arr(b))
    } else {
        u32::from_be_bytes(arr(b))
    }
}

/// The value of primitive `p` from its `p.size()` bytes.
#[inline]
fn prim_value(p: Primitive, b: &[u8], le: bool) -> Value {
    macro_rules! num {
        ($t:ty) => {{
            let a = arr(b);
            if le {
                <$t>::from_le_bytes(a)
            } else {
                <$t>::from_be_bytes(a)
            }
        }};
    }
    match p {
        Primitive::Bool => Value::Bool(b[0] != 0),
        Primitive::Byte | Primitive::Char | Primitive::UInt8 => Value::UInt(b[0].into()),
        Primitive::Int8 => Value::Int(i8::from_le_bytes([b[0]]).into()),
        Primitive::Int16 => Value::Int(num!(i16).into()),
        Primitive::UInt16 => Value::UInt(num!(u16).into()),
        Primitive::Int32 => Value::Int(num!(i32).into()),
        Primitive::UInt32 => Value::UInt(num!(u32).into()),
        Primitive::Int64 => Value::Int(num!(i64)),
        Primitive::UInt64 => Value::UInt(num!(u64)),
        Primitive::Float32 => Value::F32(num!(f32)),
        Primitive::Float64 => Value::F64(num!(f64)),
    }
}

/// Fewest bytes one element takes on the wire.
fn elem_min_size(msgs: &[MsgDef], elem: &Elem) -> usize {
    match *elem {
        Elem::Prim(p) => p.size(),
        Elem::String { .. } | Elem::WString { .. } => 4,
        Elem::Msg(i) => msgs[i].min_size,
    }
}

/// Decodes a whole CDR payload (encapsulation header included) of the schema's root type.
pub fn decode(schema: &Schema, payload: &[u8]) -> Result<Value, LogError> {
    let run = || {
        let mut r = Reader::new(payload)?;
        read_msg(schema.messages(), schema.root_index(), &mut r)
    };
    run().map_err(|f| f.into_error(schema))
}

fn read_msg(msgs: &[MsgDef], i: usize, r: &mut Reader) -> Res<Value> {
    let def = &msgs[i];
    let mut values = Vec::with_capacity(def.fields.len());
    if def.fields.is_empty() {
        r.take(1)
            .map_err(|f| f.field("(dummy byte of an empty message)"))?;
    }
    for f in &def.fields {
        values.push(read_field(msgs, &f.ty, r).map_err(|e| e.field(&f.name))?);
    }
    Ok(Value::Struct(Struct {
        names: def.names.clone(),
        values,
    }))
}

fn read_field(msgs: &[MsgDef], ty: &FieldType, r: &mut Reader) -> Res<Value> {
    let min = elem_min_size(msgs, &ty.elem);
    let n = match ty.array {
        ArrayKind::Single => return read_elem(msgs, &ty.elem, r),
        ArrayKind::Fixed(n) => {
            r.check_fits(n, min, r.offset())?;
            n
        }
        ArrayKind::Unbounded => r.count(None, min)?,
        ArrayKind::Bounded(b) => r.count(Some(b), min)?,
    };
    if let Elem::Prim(p) = ty.elem {
        // Elements of one primitive type are contiguous once the first is aligned.
        if n == 0 {
            return Ok(Value::Array(Vec::new()));
        }
        // n * size <= bytes left was checked above, so this cannot overflow.
        r.align(p.size());
        let all = r.take(n * p.size())?;
        return Ok(Value::Array(
            all.chunks_exact(p.size())
                .map(|b| prim_value(p, b, r.le))
                .collect(),
        ));
    }
    let mut items = Vec::with_capacity(n);
    for k in 0..n {
        items.push(read_elem(msgs, &ty.elem, r).map_err(|e| e.index(k))?);
    }
    Ok(Value::Array(items))
}

fn read_elem(msgs: &[MsgDef], elem: &Elem, r: &mut Reader) -> Res<Value> {
    match *elem {
        Elem::Prim(p) => {
            let b = r.prim(p)?;
            Ok(prim_value(p, b, r.le))
        }
        Elem::String { bound } => r.string(bound).map(Value::String),
        Elem::WString { bound } => r.wstring(bound).map(Value::String),
        Elem::Msg(i) => read_msg(msgs, i, r),
    }
}

/// Extracts selected numeric fields of a message as f64, without building a [`Value`]: the
/// fast path for turning logs into time series.
///
/// Compiled once per schema from field paths (`twist.twist.linear.x`, `rpm.rpm`,
/// `pose.covariance[35]`, `items[2].y`) into a small program that skips what is not wanted
/// (runs of fixed-size fields collapse into one bounds-checked jump) and stops after the last
/// wanted field. It checks only what it reads or skips; when it fails, the payload is decoded
/// in full to report the first problem with its field path.
#[derive(Debug, Clone)]
pub struct FieldPicker {
    schema: Schema,
    paths: Vec<String>,
    ops: Vec<Op>,
}

#[derive(Debug, Clone, PartialEq)]
enum Op {
    /// Align, then jump over `size` bytes.
    Skip {
        align: usize,
        size: usize,
    },
    /// Read a number into output slot `slot`.
    Read {
        prim: Primitive,
        slot: usize,
    },
    /// Skip a string / wstring.
    String,
    WString,
    /// Skip `n` elements that each need `body` to be walked.
    Repeat {
        n: usize,
        body: Vec<Op>,
    },
    /// A sequence: elements listed in `picked` (by index) run their own ops, the others are
    /// skipped with `body`.
    Seq {
        bound: Option<usize>,
        min_size: usize,
        body: Body,
        picked: Vec<(usize, Vec<Op>)>,
    },
}

/// How to skip one element of a sequence.
#[derive(Debug, Clone, PartialEq)]
enum Body {
    /// A primitive of this size: all skipped elements go in one jump.
    Prim(usize),
    Ops(Vec<Op>),
}

impl Op {
    fn reads(&self) -> bool {
        match self {
            Op::Read { .. } => true,
            Op::Seq { picked, .. } => !picked.is_empty(),
            _ => false,
        }
    }
}

/// The picks below a field: the tree of requested paths, by field or element index.
#[derive(Debug)]
enum Pick {
    Empty,
    Leaf(usize),
    Fields(BTreeMap<usize, Pick>),
    Elems(BTreeMap<usize, Pick>),
}

impl FieldPicker {
    /// Compiles the picker for `paths`, which must each lead to a number (or bool) in the
    /// schema's root type. Output slot `i` is `paths[i]`.
    pub fn new(schema: &Schema, paths: &[&str]) -> Result<Self, LogError> {
        let mut root = Pick::Fields(BTreeMap::new());
        for (slot, path) in paths.iter().enumerate() {
            insert_pick(schema, &mut root, path, slot)?;
        }
        let mut ops = Vec::new();
        if let Pick::Fields(fields) = &root {
            emit_msg(
                schema.messages(),
                schema.root_index(),
                Some(fields),
                &mut ops,
            );
        }
        // Nothing after the last read is needed.
        while ops.last().is_some_and(|op| !op.reads()) {
            ops.pop();
        }
        Ok(Self {
            schema: schema.clone(),
            paths: paths.iter().map(|p| p.to_string()).collect(),
            ops,
        })
    }

    /// The paths, in output order.
    pub fn paths(&self) -> &[String] {
        &self.paths
    }

    pub fn len(&self) -> usize {
        self.paths.len()
    }

    pub fn is_empty(&self) -> bool {
        self.paths.is_empty()
    }

    /// Writes the picked fields of `payload` into `out[..self.len()]`; a sequence element
    /// beyond the sequence's length gives NaN.
    pub fn pick(&self, payload: &[u8], out: &mut [f64]) -> Result<(), LogError> {
        let Some(out) = out.get_mut(..self.paths.len()) else {
            return Err(LogError::Other(format!(
                "FieldPicker::pick: output has {} slots, {} needed",
                out.len(),
                self.paths.len()
            )));
        };
        out.fill(f64::NAN);
        let res = Reader::new(payload).and_then(|mut r| run(&self.ops, &mut r, out));
        res.map_err(|fail| match decode(&self.schema, payload) {
            Err(e) => e,
            Ok(_) => fail.into_error(&self.schema),
        })
    }

    /// [`Self::pick`] into a new vector.
    pub fn pick_vec(&self, payload: &[u8]) -> Result<Vec<f64>, LogError> {
        let mut out = vec![f64::NAN; self.paths.len()];
        self.pick(payload, &mut out)?;
        Ok(out)
    }
}

/// Adds `path` (output `slot`) to the pick tree.
fn insert_pick(schema: &Schema, root: &mut Pick, path: &str, slot: usize) -> Result<(), LogError> {
    let err = |msg: String| LogError::FieldPath {
        type_name: schema.root().full_name(),
        path: path.to_string(),
        msg,
    };
    let segs = parse_path(path).ok_or_else(|| {
        err("malformed; write e.g. `twist.twist.linear.x` or `covariance[3]`".into())
    })?;
    let mut def = schema.root();
    let mut node = root;
    let mut i = 0;
    loop {
        let Some(Seg::Field(name)) = segs.get(i).copied() else {
            return Err(err("expected a field name".into()));
        };
        i += 1;
        let (fi, f) = def
            .field(name)
            .ok_or_else(|| err(format!("{} has no field `{name}`", def.full_name())))?;
        let Pick::Fields(map) = node else {
            return Err(err("conflicts with another path".into()));
        };
        node = map.entry(fi).or_insert(Pick::Empty);
        match (f.ty.array, segs.get(i).copied()) {
            (ArrayKind::Single, Some(Seg::Index(_))) => {
                return Err(err(format!("`{name}` is not an array")))
            }
            (ArrayKind::Single, _) => {}
            (array, Some(Seg::Index(k))) => {
                i += 1;
                let len = match array {
                    ArrayKind::Fixed(n) | ArrayKind::Bounded(n) => n,
                    _ => usize::MAX,
                };
                if k >= len {
                    return Err(err(format!(
                        "index {k} is out of range for `{name}` ({})",
                        f.type_text
                    )));
                }
                if matches!(node, Pick::Empty) {
                    *node = Pick::Elems(BTreeMap::new());
                }
                let Pick::Elems(elems) = node else {
                    return Err(err("conflicts with another path".into()));
                };
                node = elems.entry(k).or_insert(Pick::Empty);
            }
            (_, _) => {
                return Err(err(format!(
                    "`{name}` is an array: pick one element, e.g. `{name}[0]`"
                )))
            }
        }
        let last = i == segs.len();
        match (&f.ty.elem, last) {
            (Elem::Prim(_), true) if matches!(node, Pick::Empty) => {
                *node = Pick::Leaf(slot);
                return Ok(());
            }
            (Elem::Prim(_), true) => return Err(err("is listed twice".into())),
            (Elem::Prim(_), false) => {
                return Err(err(format!("`{name}` is a number and has no fields")))
            }
            (Elem::String { .. } | Elem::WString { .. }, _) => {
                return Err(err(format!("`{name}` is a string, not a number")))
            }
            (Elem::Msg(j), true) => {
                return Err(err(format!(
                    "`{name}` is a {} message, not a number",
                    schema.messages()[*j].full_name()
                )))
            }
            (Elem::Msg(j), false) => {
                def = &schema.messages()[*j];
                if matches!(node, Pick::Empty) {
                    *node = Pick::Fields(BTreeMap::new());
                }
            }
        }
    }
}

fn emit_msg(msgs: &[MsgDef], i: usize, picks: Option<&BTreeMap<usize, Pick>>, ops: &mut Vec<Op>) {
    let def = &msgs[i];
    if def.fields.is_empty() {
        push_skip(ops, 1, 1);
    }
    for (fi, f) in def.fields.iter().enumerate() {
        emit_field(msgs, &f.ty, picks.and_then(|p| p.get(&fi)), ops);
    }
}

fn emit_field(msgs: &[MsgDef], ty: &FieldType, pick: Option<&Pick>, ops: &mut Vec<Op>) {
    let elems = match pick {
        Some(Pick::Elems(m)) => Some(m),
        _ => None,
    };
    match ty.array {
        ArrayKind::Single => emit_elem(msgs, &ty.elem, pick, ops),
        ArrayKind::Fixed(n) => {
            let mut next = 0;
            for (&k, p) in elems.into_iter().flatten() {
                emit_repeat(msgs, &ty.elem, k - next, ops);
                emit_elem(msgs, &ty.elem, Some(p), ops);
                next = k + 1;
            }
            emit_repeat(msgs, &ty.elem, n - next, ops);
        }
        ArrayKind::Unbounded | ArrayKind::Bounded(_) => {
            let body = match ty.elem {
                Elem::Prim(p) => Body::Prim(p.size()),
                _ => {
                    let mut body = Vec::new();
                    emit_elem(msgs, &ty.elem, None, &mut body);
                    Body::Ops(body)
                }
            };
            let picked = elems
                .into_iter()
                .flatten()
                .map(|(&k, p)| {
                    let mut elem_ops = Vec::new();
                    emit_elem(msgs, &ty.elem, Some(p), &mut elem_ops);
                    (k, elem_ops)
                })
                .collect();
            ops.push(Op::Seq {
                bound: match ty.array {
                    ArrayKind::Bounded(b) => Some(b),
                    _ => None,
                },
                min_size: elem_min_size(msgs, &ty.elem),
                body,
                picked,
            });
        }
    }
}

/// Skips `n` elements of a fixed array.
fn emit_repeat(msgs: &[MsgDef], elem: &Elem, n: usize, ops: &mut Vec<Op>) {
    if n == 0 {
        return;
    }
    if let Elem::Prim(p) = elem {
        return push_skip(ops, p.size(), n.saturating_mul(p.size()));
    }
    let mut body = Vec::new();
    emit_elem(msgs, elem, None, &mut body);
    // Fixed-size elements that keep their alignment collapse into one jump.
    let jump = match body[..] {
        [Op::Skip { align, size }] if size % align == 0 => Some((align, size)),
        _ => None,
    };
    match jump {
        Some((align, size)) => push_skip(ops, align, n.saturating_mul(size)),
        None if n == 1 => ops.extend(body),
        None => ops.push(Op::Repeat { n, body }),
    }
}

fn emit_elem(msgs: &[MsgDef], elem: &Elem, pick: Option<&Pick>, ops: &mut Vec<Op>) {
    match *elem {
        Elem::Prim(prim) => match pick {
            Some(Pick::Leaf(slot)) => ops.push(Op::Read { prim, slot: *slot }),
            _ => push_skip(ops, prim.size(), prim.size()),
        },
        Elem::String { .. } => ops.push(Op::String),
        Elem::WString { .. } => ops.push(Op::WString),
        Elem::Msg(j) => {
            let fields = match pick {
                Some(Pick::Fields(m)) => Some(m),
                _ => None,
            };
            emit_msg(msgs, j, fields, ops);
        }
    }
}

/// Appends a skip, merging it into the previous one when the previous leaves the position
/// aligned for it (alignments are powers of two, so `align <= a` and `align | s` suffice).
fn push_skip(ops: &mut Vec<Op>, align: usize, size: usize) {
    if let Some(Op::Skip { align: a, size: s }) = ops.last_mut() {
        if align <= *a && *s % align == 0 {
            *s = s.saturating_add(size);
            return;
        }
    }
    ops.push(Op::Skip { align, size });
}

fn run(ops: &[Op], r: &mut Reader, out: &mut [f64]) -> Res<()> {
    for op in ops {
        match op {
            Op::Skip { align, size } => {
                r.align(*align);
                r.take(*size)?;
            }
            Op::Read { prim, slot } => {
                let b = r.prim(*prim)?;
                if let (Some(o), Some(v)) =
                    (out.get_mut(*slot), prim_value(*prim, b, r.le).as_f64())
                {
                    *o = v;
                }
            }
            Op::String => {
                let n = r.u32()? as usize;
                r.take(n)?;
            }
            Op::WString => {
                let n = r.u32()? as usize;
                r.take(n.saturating_mul(4))?;
            }
            Op::Repeat { n, body } => {
                // Every element consumes at least one byte, so this ends with the payload.
                for _ in 0..*n {
                    run(body, r, out)?;
                }
            }
            Op::Seq {
                bound,
                min_size,
                body,
                picked,
            } => {
                let n = r.count(*bound, *min_size)?;
                let mut done = 0;
                for (k, elem_ops) in picked {
                    if *k >= n {
                        break;
                    }
                    skip_elems(body, k - done, r, out)?;
                    run(elem_ops, r, out)?;
                    done = k + 1;
                }
                skip_elems(body, n - done, r, out)?;
            }
        }
    }
    Ok(())
}

fn skip_elems(body: &Body, k: usize, r: &mut Reader, out: &mut [f64]) -> Res<()> {
    match body {
        Body::Prim(_) if k == 0 => {}
        Body::Prim(size) => {
            r.align(*size);
            r.take(k * size)?;
        }
        Body::Ops(ops) => {
            for _ in 0..k {
                run(ops, r, out)?;
            }
        }
    }
    Ok(())
}

/// Builds a little-endian CDR payload field by field, applying the alignment rules; what the
/// log writer uses to encode typed messages.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

/// A length as the uint32 CDR needs.
///
/// # Panics
/// If `n` does not fit in a uint32: CDR cannot express it.
fn len_u32(n: usize) -> u32 {
    u32::try_from(n).unwrap_or_else(|_| panic!("CDR lengths are uint32; {n} does not fit"))
}

macro_rules! put {
    ($($(#[$doc:meta])* $name:ident: $t:ty;)*) => {$(
        $(#[$doc])*
        pub fn $name(&mut self, v: $t) -> &mut Self {
            self.align(std::mem::size_of::<$t>());
            self.buf.extend_from_slice(&v.to_le_bytes());
            self
        }
    )*};
}

impl CdrWriter {
    /// A payload holding just the little-endian encapsulation header `00 01 00 00`.
    pub fn new() -> Self {
        Self {
            buf: vec![0, 1, 0, 0],
        }
    }

    fn align(&mut self, n: usize) {
        let len = (self.buf.len() - HEADER).next_multiple_of(n) + HEADER;
        self.buf.resize(len, 0);
    }

    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.u8(v.into())
    }

    /// Also for `byte` and `char`.
    pub fn u8(&mut self, v: u8) -> &mut Self {
        self.buf.push(v);
        self
    }

    pub fn i8(&mut self, v: i8) -> &mut Self {
        self.buf.extend_from_slice(&v.to_le_bytes());
        self
    }

    put! {
        i16: i16;
        u16: u16;
        i32: i32;
        u32: u32;
        i64: i64;
        u64: u64;
        f32: f32;
        f64: f64;
    }

    /// A string: uint32 length counting the NUL, the bytes, the NUL.
    ///
    /// # Panics
    /// If the string is 4 GiB or longer.
    pub fn string(&mut self, s: &str) -> &mut Self {
        self.u32(len_u32(s.len() + 1));
        self.buf.extend_from_slice(s.as_bytes());
        self.u8(0)
    }

    /// A wstring: uint32 count of UTF-16 code units, each as a uint32 (see the module doc).
    pub fn wstring(&mut self, s: &str) -> &mut Self {
        self.u32(len_u32(s.encode_utf16().count()));
        for unit in s.encode_utf16() {
            self.u32(unit.into());
        }
        self
    }

    /// The count that starts a sequence (`T[]`, `T[<=N]`); write the elements after it.
    pub fn sequence_len(&mut self, n: usize) -> &mut Self {
        self.u32(len_u32(n))
    }

    /// Bytes written so far, header included.
    pub fn len(&self) -> usize {
        self.buf.len()
    }

    /// Always false: there is at least the header.
    pub fn is_empty(&self) -> bool {
        self.buf.is_empty()
    }

    pub fn into_bytes(self) -> Vec<u8> {
        self.buf
    }
}

/// Encodes `value` (a [`Value::Struct`] of the schema's root type, fields looked up by name)
/// as a little-endian CDR payload.
pub fn encode(schema: &Schema, value: &Value) -> Result<Vec<u8>, LogError> {
    let mut w = CdrWriter::new();
    write_msg(schema.messages(), schema.root_index(), value, &mut w).map_err(|f| {
        let field: String = f.path.iter().rev().map(String::as_str).collect();
        LogError::Encode {
            type_name: schema.root().full_name(),
            field: field.strip_prefix('.').unwrap_or(&field).to_string(),
            msg: f.msg,
        }
    })?;
    Ok(w.into_bytes())
}

fn mismatch(want: &str, v: &Value) -> Box<Fail> {
    Fail::at(0, format!("expected {want}, found {}", v.kind()))
}

fn write_msg(msgs: &[MsgDef], i: usize, v: &Value, w: &mut CdrWriter) -> Res<()> {
    let def = &msgs[i];
    let Value::Struct(s) = v else {
        return Err(mismatch(&format!("a {} struct", def.full_name()), v));
    };
    if let Some((name, _)) = s.iter().find(|(n, _)| def.field(n).is_none()) {
        return Err(Fail::at(
            0,
            format!("{} has no field `{name}`", def.full_name()),
        ));
    }
    if def.fields.is_empty() {
        w.u8(0);
    }
    for f in &def.fields {
        let fv = s
            .get(&f.name)
            .ok_or_else(|| Fail::at(0, "missing".into()).field(&f.name))?;
        write_field(msgs, &f.ty, fv, w).map_err(|e| e.field(&f.name))?;
    }
    Ok(())
}

fn write_field(msgs: &[MsgDef], ty: &FieldType, v: &Value, w: &mut CdrWriter) -> Res<()> {
    if ty.array == ArrayKind::Single {
        return write_elem(msgs, &ty.elem, v, w);
    }
    let Value::Array(items) = v else {
        return Err(mismatch("an array", v));
    };
    match ty.array {
        ArrayKind::Fixed(n) if items.len() != n => {
            return Err(Fail::at(
                0,
                format!("{} elements for an array of {n}", items.len()),
            ))
        }
        ArrayKind::Bounded(b) if items.len() > b => {
            return Err(Fail::at(
                0,
                format!("{} elements for an array of at most {b}", items.len()),
            ))
        }
        ArrayKind::Unbounded | ArrayKind::Bounded(_) => {
            w.sequence_len(items.len());
        }
        _ => {}
    }
    for (k, item) in items.iter().enumerate() {
        write_elem(msgs, &ty.elem, item, w).map_err(|e| e.index(k))?;
    }
    Ok(())
}

fn write_elem(msgs: &[MsgDef], elem: &Elem, v: &Value, w: &mut CdrWriter) -> Res<()> {
    match (elem, v) {
        (Elem::Prim(p), v) => write_prim(*p, v, w)?,
        (Elem::String { bound } | Elem::WString { bound }, Value::String(s)) => {
            let wide = matches!(elem, Elem::WString { .. });
            let len = if wide {
                s.encode_utf16().count()
            } else {
                s.len()
            };
            if let Some(b) = bound.filter(|b| len > *b) {
                return Err(Fail::at(
                    0,
                    format!("string of length {len} exceeds its bound {b}"),
                ));
            }
            if wide {
                w.wstring(s);
            } else {
                w.string(s);
            }
        }
        (Elem::String { .. } | Elem::WString { .. }, v) => return Err(mismatch("a string", v)),
        (Elem::Msg(j), v) => write_msg(msgs, *j, v, w)?,
    }
    Ok(())
}

fn write_prim(p: Primitive, v: &Value, w: &mut CdrWriter) -> Res<()> {
    let int = || -> Res<i128> {
        let i = match *v {
            Value::Int(i) => i128::from(i),
            Value::UInt(u) => i128::from(u),
            _ => return Err(mismatch(&format!("an integer for {}", p.name()), v)),
        };
        let (lo, hi) = p.int_range().unwrap_or((0, 0));
        if i < lo || i > hi {
            return Err(Fail::at(0, format!("{i} is out of range for {}", p.name())));
        }
        Ok(i)
    };
    let float = || v.as_f64().ok_or_else(|| mismatch("a number", v));
    // The `as` casts below are exact: `int()` checked the range.
    match p {
        Primitive::Bool => match v {
            Value::Bool(b) => w.bool(*b),
            _ => return Err(mismatch("a bool", v)),
        },
        Primitive::Byte | Primitive::Char | Primitive::UInt8 => w.u8(int()? as u8),
        Primitive::Int8 => w.i8(int()? as i8),
        Primitive::Int16 => w.i16(int()? as i16),
        Primitive::UInt16 => w.u16(int()? as u16),
        Primitive::Int32 => w.i32(int()? as i32),
        Primitive::UInt32 => w.u32(int()? as u32),
        Primitive::Int64 => w.i64(int()? as i64),
        Primitive::UInt64 => w.u64(int()? as u64),
        Primitive::Float32 => match *v {
            Value::F32(f) => w.f32(f),
            _ => w.f32(float()? as f32),
        },
        Primitive::Float64 => w.f64(float()?),
    };
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::msgdef::SEPARATOR;

    fn schema(text: &str) -> Schema {
        Schema::parse("t/msg/Root", text).unwrap()
    }

    const MIXED: &str = "uint8 a\nfloat64 b\nuint16 c\nint32 d\nstring e\nuint8 f\nint64 g\n";

    /// MIXED with a=1, b=2.5, c=3, d=-4, e="hi", f=5, g=-6, laid out by hand: offsets count
    /// from the end of the 4-byte header.
    fn mixed_by_hand(le: bool) -> Vec<u8> {
        let mut p = vec![0, u8::from(le), 0, 0];
        let put = |p: &mut Vec<u8>, le_bytes: &[u8]| {
            if le {
                p.extend_from_slice(le_bytes)
            } else {
                p.extend(le_bytes.iter().rev())
            }
        };
        p.push(1); // a @0
        p.extend([0; 7]); // pad to 8
        put(&mut p, &2.5f64.to_le_bytes()); // b @8
        put(&mut p, &3u16.to_le_bytes()); // c @16
        p.extend([0; 2]); // pad to 20
        put(&mut p, &(-4i32).to_le_bytes()); // d @20
        put(&mut p, &3u32.to_le_bytes()); // e length @24, counting the NUL
        p.extend(b"hi\0"); // @28..31
        p.push(5); // f @31
        put(&mut p, &(-6i64).to_le_bytes()); // g @32, already aligned
        assert_eq!(p.len(), 4 + 40);
        p
    }

    fn mixed_json() -> serde_json::Value {
        serde_json::json!({"a": 1, "b": 2.5, "c": 3, "d": -4, "e": "hi", "f": 5, "g": -6})
    }

    #[test]
    fn alignment_by_hand_both_endians() {
        let s = schema(MIXED);
        for le in [true, false] {
            assert_eq!(
                decode(&s, &mixed_by_hand(le)).unwrap().to_json(),
                mixed_json()
            );
        }
        let mut w = CdrWriter::new();
        w.u8(1).f64(2.5).u16(3).i32(-4).string("hi").u8(5).i64(-6);
        let bytes = w.into_bytes();
        assert_eq!(bytes, mixed_by_hand(true));
        let v = decode(&s, &bytes).unwrap();
        assert_eq!(encode(&s, &v).unwrap(), bytes);
        let p = FieldPicker::new(&s, &["g", "a", "d", "b"]).unwrap();
        assert_eq!(
            p.pick_vec(&mixed_by_hand(false)).unwrap(),
            vec![-6.0, 1.0, -4.0, 2.5]
        );
    }

    #[test]
    fn empty_sequence_adds_no_padding() {
        // count @0..4, no elements, then the uint8 right after the count.
        let s = schema("float64[] v\nuint8 x\nfloat64 y\n");
        let bytes = [
            0, 1, 0, 0, 0, 0, 0, 0, 7, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xf0, 0x3f,
        ];
        let v = decode(&s, &bytes).unwrap();
        assert_eq!(v.to_json(), serde_json::json!({"v": [], "x": 7, "y": 1.0}));
        let mut w = CdrWriter::new();
        w.sequence_len(0).u8(7).f64(1.0);
        assert_eq!(w.into_bytes(), bytes);
        // One element: aligned to 8 after the count.
        let mut w = CdrWriter::new();
        w.sequence_len(1).f64(0.5).u8(7).f64(1.0);
        let bytes = w.into_bytes();
        assert_eq!(bytes.len(), 4 + 8 + 8 + 8 + 8);
        assert_eq!(
            decode(&s, &bytes).unwrap().get("v[0]"),
            Some(&Value::F64(0.5))
        );
    }

    fn nested_schema() -> Schema {
        schema(&format!(
            "Inner[] items\nInner[2] fixed\nEmpty[] empties\nuint8 tail\nConsts c\nint16 after\n\
             {SEPARATOR}\nMSG: t/Inner\nuint8 x\nfloat64 y\nstring s\n\
             {SEPARATOR}\nMSG: t/Empty\n# only constants: one dummy byte on the wire\nint32 FOO=3\nstring S=\"x\"\n\
             {SEPARATOR}\nMSG: t/Consts\nuint8 A=1\n"
        ))
    }

    fn nested_payload() -> Vec<u8> {
        let mut w = CdrWriter::new();
        w.sequence_len(3);
        for k in 0..3u8 {
            w.u8(k)
                .f64(f64::from(k) + 0.5)
                .string(&"s".repeat(k.into()));
        }
        for k in 0..2u8 {
            w.u8(10 + k).f64(f64::from(k) - 0.25).string("");
        }
        w.sequence_len(2).u8(0).u8(0);
        w.u8(9).u8(0).i16(-2);
        w.into_bytes()
    }

    #[test]
    fn nested_arrays_of_structs_and_empty_messages() {
        let s = nested_schema();
        assert_eq!(s.find("t/Empty").unwrap().constants.len(), 2);
        let bytes = nested_payload();
        let v = decode(&s, &bytes).unwrap();
        let want = serde_json::json!({
            "items": [{"x": 0, "y": 0.5, "s": ""}, {"x": 1, "y": 1.5, "s": "s"}, {"x": 2, "y": 2.5, "s": "ss"}],
            "fixed": [{"x": 10, "y": -0.25, "s": ""}, {"x": 11, "y": 0.75, "s": ""}],
            "empties": [{}, {}],
            "tail": 9,
            "c": {},
            "after": -2,
        });
        assert_eq!(v.to_json(), want);
        assert_eq!(v.get("items[2].s").and_then(Value::as_str), Some("ss"));
        assert_eq!(v.get("fixed[1].y").and_then(Value::as_f64), Some(0.75));
        assert_eq!(v.get("items[3].y"), None);
        assert_eq!(encode(&s, &v).unwrap(), bytes);

        let paths = [
            "after",
            "items[1].y",
            "fixed[1].x",
            "items[7].y",
            "tail",
            "items[0].x",
        ];
        let p = FieldPicker::new(&s, &paths).unwrap();
        let got = p.pick_vec(&bytes).unwrap();
        for (path, g) in paths.iter().zip(&got) {
            match v.get(path).and_then(Value::as_f64) {
                Some(want) => assert_eq!(*g, want, "{path}"),
                None => assert!(g.is_nan(), "{path}"),
            }
        }
    }

    #[test]
    fn picker_program_is_compact() {
        let s = schema(&format!(
            "Hdr header\nfloat64[36] cov\nP p\nuint8 flag\nP[4] ps\nint32 last\nstring unused\n\
             {SEPARATOR}\nMSG: t/Hdr\nint32 sec\nuint32 nanosec\nstring frame_id\n\
             {SEPARATOR}\nMSG: t/P\nfloat64 x\nfloat64 y\nfloat64 z\n"
        ));
        let p = FieldPicker::new(&s, &["p.y", "ps[2].z", "header.sec", "last"]).unwrap();
        let read = |prim, slot| Op::Read { prim, slot };
        assert_eq!(
            p.ops,
            vec![
                read(Primitive::Int32, 2),
                Op::Skip { align: 4, size: 4 },
                Op::String,
                Op::Skip {
                    align: 8,
                    size: 288 + 8
                },
                read(Primitive::Float64, 0),
                // p.z and flag: the uint8 needs no alignment after an aligned float64.
                Op::Skip {
                    align: 8,
                    size: 8 + 1
                },
                // ps[0], ps[1], ps[2].x, ps[2].y.
                Op::Skip {
                    align: 8,
                    size: 2 * 24 + 16
                },
                read(Primitive::Float64, 1),
                Op::Skip { align: 8, size: 24 },
                read(Primitive::Int32, 3),
            ]
        );
    }

    #[test]
    fn picker_path_errors() {
        let s = nested_schema();
        for (path, want) in [
            ("nope", "has no field `nope`"),
            ("items", "is an array: pick one element"),
            ("items[0]", "is a t/msg/Inner message, not a number"),
            ("items[0].s", "is a string, not a number"),
            ("tail[0]", "is not an array"),
            ("tail.x", "is a number and has no fields"),
            ("fixed[2].x", "index 2 is out of range"),
            ("a..b", "malformed"),
        ] {
            let e = FieldPicker::new(&s, &[path]).unwrap_err().to_string();
            assert!(e.contains(want), "{path}: {e}");
        }
        let e = FieldPicker::new(&s, &["tail", "tail"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("listed twice"), "{e}");
    }

    #[test]
    fn bounded_arrays_and_strings() {
        let s = schema("int16[<=3] a\nstring<=2 b\nuint8[2] fixed\n");
        let mut w = CdrWriter::new();
        w.sequence_len(3)
            .i16(1)
            .i16(2)
            .i16(3)
            .string("ab")
            .u8(1)
            .u8(2);
        let ok = w.into_bytes();
        assert_eq!(
            decode(&s, &ok).unwrap().to_json(),
            serde_json::json!({"a": [1, 2, 3], "b": "ab", "fixed": [1, 2]})
        );

        let mut w = CdrWriter::new();
        w.sequence_len(4).i16(1).i16(2).i16(3).i16(4).string("ab");
        let e = decode(&s, &w.into_bytes()).unwrap_err().to_string();
        assert!(
            e.contains("field `a` at byte 4: sequence of 4 elements exceeds its bound 3"),
            "{e}"
        );

        let mut w = CdrWriter::new();
        w.sequence_len(0).string("abc");
        let e = decode(&s, &w.into_bytes()).unwrap_err().to_string();
        assert!(
            e.contains("field `b` at byte 12: string of 3 bytes exceeds its bound 2"),
            "{e}"
        );

        let bad = Value::Struct(Struct::new(vec![
            ("a".into(), Value::Array(vec![Value::Int(1); 4])),
            ("b".into(), Value::String("".into())),
            (
                "fixed".into(),
                Value::Array(vec![Value::UInt(1), Value::UInt(2)]),
            ),
        ]));
        let e = encode(&s, &bad).unwrap_err().to_string();
        assert!(
            e.contains("field `a`: 4 elements for an array of at most 3"),
            "{e}"
        );
    }

    #[test]
    fn truncated_payloads_fail_cleanly() {
        let s = nested_schema();
        let bytes = nested_payload();
        let p = FieldPicker::new(&s, &["after", "items[2].y"]).unwrap();
        for n in 0..bytes.len() {
            let cut = &bytes[..n];
            let e = decode(&s, cut).unwrap_err();
            assert!(matches!(e, LogError::Decode { .. }), "{n}: {e}");
            assert!(p.pick_vec(cut).is_err(), "{n}");
        }
        let e = decode(&schema(MIXED), &mixed_by_hand(true)[..15])
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "decoding t/msg/Root: field `b` at byte 12: needs 8 bytes, only 3 left"
        );
        // The 3 items need at least 3 x 13 bytes: a shorter payload fails at the count.
        let e = decode(&s, &bytes[..40]).unwrap_err().to_string();
        assert!(e.contains("field `items` at byte 4: 3 elements of at least 13 bytes cannot fit in the 32 bytes left"), "{e}");
        let e = decode(&s, &bytes[..57]).unwrap_err().to_string();
        assert!(
            e.contains("field `items[2].s` at byte 56: needs 3 bytes, only 1 left"),
            "{e}"
        );
    }

    #[test]
    fn hostile_lengths_and_bytes() {
        let s = schema("Inner[] items\nstring name\n===\nMSG: t/Inner\nuint8 x\n");
        // An absurd count is refused before anything is allocated.
        let mut w = CdrWriter::new();
        w.u32(u32::MAX).u8(1);
        let e = decode(&s, &w.into_bytes()).unwrap_err().to_string();
        assert!(e.contains("field `items` at byte 4: 4294967295 elements of at least 1 bytes cannot fit in the 1 bytes left"), "{e}");
        // A string length beyond the payload.
        let mut w = CdrWriter::new();
        w.sequence_len(0).u32(1000).u8(b'a');
        let e = decode(&s, &w.into_bytes()).unwrap_err().to_string();
        assert!(
            e.contains("field `name` at byte 12: needs 1000 bytes, only 1 left"),
            "{e}"
        );
        // Invalid UTF-8 and a missing NUL.
        let mut w = CdrWriter::new();
        w.sequence_len(0).u32(4).u8(b'a').u8(0xff).u8(b'b').u8(0);
        let e = decode(&s, &w.into_bytes()).unwrap_err().to_string();
        assert!(e.contains("field `name` at byte 13: invalid UTF-8"), "{e}");
        let mut w = CdrWriter::new();
        w.sequence_len(0).u32(2).u8(b'a').u8(b'b');
        let e = decode(&s, &w.into_bytes()).unwrap_err().to_string();
        assert!(e.contains("not NUL-terminated"), "{e}");
        // Encapsulations other than plain CDR.
        for header in [[0u8, 7, 0, 0], [1, 1, 0, 0]] {
            let e = decode(&s, &header).unwrap_err().to_string();
            assert!(e.contains("unsupported encapsulation"), "{e}");
        }
        let e = decode(&s, &[0, 1]).unwrap_err().to_string();
        assert!(e.contains("shorter than the 4-byte CDR header"), "{e}");
        // A schema-declared huge fixed array is also checked against the payload.
        let s = schema("float64[100000000] big\n");
        assert!(decode(&s, &[0, 1, 0, 0, 1, 2, 3])
            .unwrap_err()
            .to_string()
            .contains("cannot fit"));
    }

    #[test]
    fn wstrings_and_all_primitives_round_trip() {
        let s = schema(
            "wstring w\nwstring<=1 short\nbool t\nbyte by\nchar ch\nint8 i8\nint16 i16\nuint32 u32\n\
             uint64 u64\nfloat32 f32\nint64 i64\n",
        );
        let mut w = CdrWriter::new();
        w.wstring("aé😀")
            .wstring("z")
            .bool(true)
            .u8(255)
            .u8(b'A')
            .i8(-128)
            .i16(-300)
            .u32(u32::MAX);
        w.u64(u64::MAX).f32(0.1).i64(i64::MIN);
        let bytes = w.into_bytes();
        // 3 code points, 4 UTF-16 units: count + 4 x 4 bytes.
        assert_eq!(&bytes[4..8], &4u32.to_le_bytes());
        let v = decode(&s, &bytes).unwrap();
        assert_eq!(v.get("w").and_then(Value::as_str), Some("aé😀"));
        assert_eq!(v.get("f32"), Some(&Value::F32(0.1)));
        assert_eq!(v.to_json()["f32"], serde_json::json!(f64::from(0.1f32)));
        assert_eq!(v.get("u64").and_then(Value::as_u64), Some(u64::MAX));
        assert_eq!(v.get("i64").and_then(Value::as_i64), Some(i64::MIN));
        assert_eq!(v.get("ch"), Some(&Value::UInt(65)));
        assert_eq!(encode(&s, &v).unwrap(), bytes);
    }
}
