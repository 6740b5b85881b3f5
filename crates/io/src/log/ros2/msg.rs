//! A parser for `ros2msg` schemas: the `.msg` text MCAP carries for ROS 2 channels.
//!
//! The text is the channel's own definition followed by each dependency, every dependency after a line
//! of `=` characters and a line `MSG: pkg/Type` (the layout rosbag2 and `mcap_ros2` write, see the
//! MCAP "ros2msg" schema encoding and the ROS 2 interface definition docs). A definition line is
//!
//! - blank or a comment (`#` to the end of the line is dropped everywhere);
//! - a constant, `TYPE NAME=VALUE`: not a field, ignored;
//! - a field, `TYPE name [DEFAULT]`: the default value is ignored.
//!
//! `TYPE` is a primitive (`bool byte char int8 uint8 int16 uint16 int32 uint32 int64 uint64 float32
//! float64 string wstring`, strings optionally bounded `string<=N`), or a message type `pkg/Type`,
//! `pkg/msg/Type` or a bare `Type` of the same package as the definition using it (`Header` alone is
//! `std_msgs/Header`); any of them may be followed by `[N]` (fixed array), `[<=N]` (bounded sequence)
//! or `[]` (unbounded sequence). `builtin_interfaces/Time` and `builtin_interfaces/Duration`
//! (`int32 sec`, `uint32 nanosec`) are known when the text does not define them.
//!
//! [`parse_ros2msg`] checks the whole schema once: every type used is defined, no type contains
//! itself, nesting is at most [`MAX_NESTING`] deep. A type with no fields is given the one `uint8`
//! that ROS 2 serializes for it (`structure_needs_at_least_one_member`), so every value takes at least
//! one byte on the wire.
//!
//! ```
//! use robodiag_io::log::ros2::msg::{parse_ros2msg, FieldType, Primitive};
//! let text = "std_msgs/Header header\nfloat32[] data # samples\nint8 MODE_A=1\n\
//!             ================\nMSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n";
//! let s = parse_ros2msg("demo/msg/Block", text).unwrap();
//! let root = s.root();
//! assert_eq!(root.name, "demo/Block");
//! assert_eq!(root.fields.len(), 2); // the constant is not a field
//! assert_eq!(root.fields[1].ty, FieldType::Primitive(Primitive::F32));
//! let err = parse_ros2msg("demo/msg/Bad", "float32 x\nfloat33 y\n").unwrap_err();
//! assert_eq!(err.to_string(), "ros2msg schema demo/Bad, line 2: unknown type float33 (no definition of demo/float33 in the schema)");
//! ```

use std::collections::HashMap;

/// Deepest nesting of message types accepted (the root counts as 1).
pub const MAX_NESTING: usize = 32;
/// Most message types in one schema.
pub const MAX_TYPES: usize = 1024;

/// A primitive ROS 2 type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Primitive {
    /// `bool` (1 byte).
    Bool,
    /// `byte` (1 byte, unsigned).
    Byte,
    /// `char` (1 byte, unsigned).
    Char,
    /// `int8`.
    I8,
    /// `uint8`.
    U8,
    /// `int16`.
    I16,
    /// `uint16`.
    U16,
    /// `int32`.
    I32,
    /// `uint32`.
    U32,
    /// `int64`.
    I64,
    /// `uint64`.
    U64,
    /// `float32`.
    F32,
    /// `float64`.
    F64,
    /// `string`, optionally bounded.
    String,
    /// `wstring`, optionally bounded.
    WString,
}

impl Primitive {
    fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "bool" => Self::Bool,
            "byte" => Self::Byte,
            "char" => Self::Char,
            "int8" => Self::I8,
            "uint8" => Self::U8,
            "int16" => Self::I16,
            "uint16" => Self::U16,
            "int32" => Self::I32,
            "uint32" => Self::U32,
            "int64" => Self::I64,
            "uint64" => Self::U64,
            "float32" => Self::F32,
            "float64" => Self::F64,
            "string" => Self::String,
            "wstring" => Self::WString,
            _ => return None,
        })
    }

    /// Size in bytes on the wire (and CDR alignment) of a numeric primitive; 4 (the length) for strings.
    pub fn size(self) -> usize {
        match self {
            Self::Bool | Self::Byte | Self::Char | Self::I8 | Self::U8 => 1,
            Self::I16 | Self::U16 => 2,
            Self::I32 | Self::U32 | Self::F32 | Self::String | Self::WString => 4,
            Self::I64 | Self::U64 | Self::F64 => 8,
        }
    }

    /// Whether it is a number (or bool): a channel value.
    pub fn is_numeric(self) -> bool {
        !matches!(self, Self::String | Self::WString)
    }
}

/// The element type of a field.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FieldType {
    /// A primitive.
    Primitive(Primitive),
    /// A message type: index into [`Schema::types`].
    Message(usize),
}

/// Whether a field is one value or several.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arity {
    /// One value.
    Single,
    /// `T[N]`: exactly N values, no count on the wire.
    Fixed(u32),
    /// `T[<=N]`: a `u32` count (at most N), then the values.
    Bounded(u32),
    /// `T[]`: a `u32` count, then the values.
    Unbounded,
}

/// One field of a message type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Field {
    /// Field name.
    pub name: String,
    /// Element type.
    pub ty: FieldType,
    /// One value, an array or a sequence.
    pub arity: Arity,
    /// Bound of a bounded string (`string<=N`), if any.
    pub string_bound: Option<u32>,
}

/// A message type: its full name (`pkg/Type`) and fields in wire order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MessageType {
    /// `pkg/Type`.
    pub name: String,
    /// Fields in order.
    pub fields: Vec<Field>,
}

/// A parsed, resolved schema: the root type (index 0) and every type it uses.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Schema {
    /// All types used; `types[0]` is the root.
    pub types: Vec<MessageType>,
    /// Smallest wire size in bytes of each type (at least 1), for bounding counts before decoding.
    pub min_size: Vec<usize>,
}

impl Schema {
    /// The channel's own message type.
    pub fn root(&self) -> &MessageType {
        &self.types[0]
    }
}

/// What is wrong with a `ros2msg` schema. `type_name` is the definition being read (`pkg/Type`) and
/// `line` the line number in the whole schema text, from 1.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MsgError {
    /// A line is neither a field, a constant nor a comment.
    #[error(
        "ros2msg schema {type_name}, line {line}: expected `TYPE NAME`, `TYPE NAME DEFAULT` or `TYPE NAME=VALUE`, found {found:?}"
    )]
    Syntax {
        /// The definition.
        type_name: String,
        /// The line.
        line: usize,
        /// The line's text (without comment).
        found: String,
    },
    /// An array or string bound is not a number below 2^32.
    #[error(
        "ros2msg schema {type_name}, line {line}: bad bound in type {found:?} (expected [N], [<=N], [] or <=N with N < 2^32)"
    )]
    BadBound {
        /// The definition.
        type_name: String,
        /// The line.
        line: usize,
        /// The type token.
        found: String,
    },
    /// A field name is not an identifier, or appears twice.
    #[error("ros2msg schema {type_name}, line {line}: bad or repeated field name {found:?}")]
    BadFieldName {
        /// The definition.
        type_name: String,
        /// The line.
        line: usize,
        /// The name.
        found: String,
    },
    /// A `MSG:` line does not name a type `pkg/Type`.
    #[error(
        "ros2msg schema, line {line}: expected `MSG: pkg/Type` after the separator, found {found:?}"
    )]
    BadSection {
        /// The line.
        line: usize,
        /// Its text.
        found: String,
    },
    /// A type used is neither a primitive nor defined in the schema.
    #[error(
        "ros2msg schema {type_name}, line {line}: unknown type {found} (no definition of {resolved} in the schema)"
    )]
    UnknownType {
        /// The definition using it.
        type_name: String,
        /// The line.
        line: usize,
        /// The type as written.
        found: String,
        /// The full name looked for.
        resolved: String,
    },
    /// A type contains itself.
    #[error("ros2msg schema {type_name}, line {line}: type {found} contains itself")]
    Recursive {
        /// The definition using it.
        type_name: String,
        /// The line.
        line: usize,
        /// The recursive type.
        found: String,
    },
    /// Types nest deeper than [`MAX_NESTING`], or there are more than [`MAX_TYPES`].
    #[error("ros2msg schema {type_name}: {what} over the limit of {limit}")]
    TooLarge {
        /// The root type.
        type_name: String,
        /// `nesting depth` or `number of types`.
        what: &'static str,
        /// The limit.
        limit: usize,
    },
}

/// A field before resolution.
struct RawField {
    name: String,
    ty: String,
    arity: Arity,
    string_bound: Option<u32>,
    line: usize,
}

struct RawType {
    fields: Vec<RawField>,
}

/// `pkg/msg/Type` → `pkg/Type`; other names unchanged.
pub fn normalize_type_name(name: &str) -> String {
    let parts: Vec<&str> = name.split('/').collect();
    match parts.as_slice() {
        [pkg, "msg", ty] => format!("{pkg}/{ty}"),
        _ => name.to_owned(),
    }
}

fn is_ident(s: &str) -> bool {
    let mut c = s.chars();
    c.next()
        .is_some_and(|f| f.is_ascii_alphabetic() || f == '_')
        && c.all(|x| x.is_ascii_alphanumeric() || x == '_')
}

fn is_type_name(s: &str) -> bool {
    !s.is_empty() && s.split('/').all(is_ident) && s.split('/').count() <= 3
}

/// Parses the schema text of channel type `name` (`pkg/msg/Type` or `pkg/Type`).
///
/// # Errors
///
/// [`MsgError`] naming the definition and line: a syntax error, a bad bound or field name, an unknown
/// or recursive type, a schema nesting deeper than [`MAX_NESTING`].
pub fn parse_ros2msg(name: &str, text: &str) -> Result<Schema, MsgError> {
    let root_name = normalize_type_name(name);
    // Sections: (type name, definition lines with their numbers).
    let mut defs: HashMap<String, RawType> = HashMap::new();
    let mut current = root_name.clone();
    let mut fields: Vec<RawField> = Vec::new();
    let mut expect_msg = false;
    for (i, raw_line) in text.lines().enumerate() {
        let line = i + 1;
        let trimmed = raw_line.trim();
        if trimmed.len() >= 3 && trimmed.bytes().all(|b| b == b'=') {
            let done = std::mem::take(&mut fields);
            defs.entry(std::mem::take(&mut current))
                .or_insert(RawType { fields: done });
            expect_msg = true;
            continue;
        }
        if expect_msg {
            if trimmed.is_empty() {
                continue;
            }
            let Some(ty) = trimmed.strip_prefix("MSG:").map(str::trim) else {
                return Err(MsgError::BadSection {
                    line,
                    found: trimmed.to_owned(),
                });
            };
            if !is_type_name(ty) || !ty.contains('/') {
                return Err(MsgError::BadSection {
                    line,
                    found: trimmed.to_owned(),
                });
            }
            current = normalize_type_name(ty);
            expect_msg = false;
            continue;
        }
        let content = raw_line.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        if let Some(f) = parse_line(&current, line, content)? {
            if fields.iter().any(|g| g.name == f.name) {
                return Err(MsgError::BadFieldName {
                    type_name: current,
                    line,
                    found: f.name,
                });
            }
            fields.push(f);
        }
    }
    if !expect_msg {
        defs.entry(current).or_insert(RawType { fields });
    }
    resolve(&root_name, &mut defs)
}

/// One definition line (comment removed, not blank): `None` for a constant.
fn parse_line(type_name: &str, line: usize, content: &str) -> Result<Option<RawField>, MsgError> {
    let syntax = || MsgError::Syntax {
        type_name: type_name.to_owned(),
        line,
        found: content.to_owned(),
    };
    let (ty_tok, rest) = content.split_once(char::is_whitespace).ok_or_else(syntax)?;
    let rest = rest.trim_start();
    let name_end = rest
        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '_'))
        .unwrap_or(rest.len());
    let (name, after) = rest.split_at(name_end);
    if name.is_empty() {
        return Err(syntax());
    }
    let after_name = after;
    let after = after.trim_start();
    let constant = after.starts_with('=');
    if !constant && !after.is_empty() && !after_name.starts_with(char::is_whitespace) {
        return Err(syntax());
    }
    let bad_bound = || MsgError::BadBound {
        type_name: type_name.to_owned(),
        line,
        found: ty_tok.to_owned(),
    };
    let (base, arity) = match ty_tok.split_once('[') {
        None => (ty_tok, Arity::Single),
        Some((base, tail)) => {
            let inner = tail.strip_suffix(']').ok_or_else(bad_bound)?;
            let arity = if inner.is_empty() {
                Arity::Unbounded
            } else if let Some(n) = inner.strip_prefix("<=") {
                Arity::Bounded(n.parse().map_err(|_| bad_bound())?)
            } else {
                Arity::Fixed(inner.parse().map_err(|_| bad_bound())?)
            };
            (base, arity)
        }
    };
    let (base, string_bound) = match base.split_once("<=") {
        None => (base, None),
        Some((b, n)) if b == "string" || b == "wstring" => {
            (b, Some(n.parse().map_err(|_| bad_bound())?))
        }
        Some(_) => return Err(bad_bound()),
    };
    if !is_type_name(base) {
        return Err(syntax());
    }
    if constant {
        if after[1..].trim().is_empty() {
            return Err(syntax());
        }
        return Ok(None);
    }
    if !after.is_empty() && !default_looks_valid(base, arity, after) {
        return Err(syntax());
    }
    if !is_ident(name) {
        return Err(MsgError::BadFieldName {
            type_name: type_name.to_owned(),
            line,
            found: name.to_owned(),
        });
    }
    Ok(Some(RawField {
        name: name.to_owned(),
        ty: base.to_owned(),
        arity,
        string_bound,
        line,
    }))
}

/// Whether `value` can be the default of a field of type `base` (a light check: the value itself is
/// not used): one number or `true`/`false` for a numeric scalar, `[…]` for an array, anything for a
/// string.
fn default_looks_valid(base: &str, arity: Arity, value: &str) -> bool {
    if arity != Arity::Single {
        return value.starts_with('[') && value.ends_with(']');
    }
    match Primitive::from_name(base) {
        Some(Primitive::String | Primitive::WString) => true,
        Some(_) => {
            value.parse::<f64>().is_ok()
                || ["true", "false", "True", "False"].contains(&value)
                || (value.len() == 3 && value.starts_with('\'') && value.ends_with('\''))
        }
        // A message type has no default.
        None => false,
    }
}

const TIME_LIKE: [&str; 2] = ["builtin_interfaces/Time", "builtin_interfaces/Duration"];

/// The full name a type written in definition `within` refers to.
fn full_name(within: &str, ty: &str) -> String {
    if ty.contains('/') {
        return normalize_type_name(ty);
    }
    if ty == "Header" {
        return "std_msgs/Header".to_owned();
    }
    match within.split_once('/') {
        Some((pkg, _)) => format!("{pkg}/{ty}"),
        None => ty.to_owned(),
    }
}

fn resolve(root: &str, defs: &mut HashMap<String, RawType>) -> Result<Schema, MsgError> {
    for t in TIME_LIKE {
        defs.entry(t.to_owned()).or_insert_with(|| RawType {
            fields: vec![
                RawField {
                    name: "sec".into(),
                    ty: "int32".into(),
                    arity: Arity::Single,
                    string_bound: None,
                    line: 0,
                },
                RawField {
                    name: "nanosec".into(),
                    ty: "uint32".into(),
                    arity: Arity::Single,
                    string_bound: None,
                    line: 0,
                },
            ],
        });
    }
    let mut r = Resolver {
        root,
        defs,
        index: HashMap::new(),
        types: Vec::new(),
        min_size: Vec::new(),
        in_progress: Vec::new(),
    };
    r.visit(root, root, 0, 1)?;
    // Types were pushed in post-order; move the root to index 0.
    let Resolver {
        mut types,
        mut min_size,
        ..
    } = r;
    let n = types.len();
    let last = n - 1;
    // Renumber: old index i → new (i + 1) % n, so the root (last) becomes 0.
    let map = |i: usize| if i == last { 0 } else { i + 1 };
    for t in &mut types {
        for f in &mut t.fields {
            if let FieldType::Message(i) = &mut f.ty {
                *i = map(*i);
            }
        }
    }
    types.rotate_right(1);
    min_size.rotate_right(1);
    Ok(Schema { types, min_size })
}

struct Resolver<'a> {
    root: &'a str,
    defs: &'a HashMap<String, RawType>,
    index: HashMap<String, usize>,
    types: Vec<MessageType>,
    min_size: Vec<usize>,
    in_progress: Vec<String>,
}

impl Resolver<'_> {
    /// Resolves type `name` (used at `line` of `user`); returns its index.
    fn visit(
        &mut self,
        name: &str,
        user: &str,
        line: usize,
        depth: usize,
    ) -> Result<usize, MsgError> {
        if let Some(&i) = self.index.get(name) {
            return Ok(i);
        }
        if self.in_progress.iter().any(|t| t == name) {
            return Err(MsgError::Recursive {
                type_name: user.to_owned(),
                line,
                found: name.to_owned(),
            });
        }
        if depth > MAX_NESTING {
            return Err(MsgError::TooLarge {
                type_name: self.root.to_owned(),
                what: "nesting depth",
                limit: MAX_NESTING,
            });
        }
        if self.types.len() >= MAX_TYPES {
            return Err(MsgError::TooLarge {
                type_name: self.root.to_owned(),
                what: "number of types",
                limit: MAX_TYPES,
            });
        }
        let defs = self.defs;
        let Some(def) = defs.get(name) else {
            return Err(MsgError::UnknownType {
                type_name: user.to_owned(),
                line,
                found: name.to_owned(),
                resolved: name.to_owned(),
            });
        };
        self.in_progress.push(name.to_owned());
        let mut fields = Vec::with_capacity(def.fields.len().max(1));
        let mut min = 0usize;
        for f in &def.fields {
            let (ty, elem_min) = match Primitive::from_name(&f.ty) {
                Some(p) => (FieldType::Primitive(p), p.size()),
                None => {
                    let full = full_name(name, &f.ty);
                    if !defs.contains_key(&full) {
                        return Err(MsgError::UnknownType {
                            type_name: name.to_owned(),
                            line: f.line,
                            found: f.ty.clone(),
                            resolved: full,
                        });
                    }
                    let i = self.visit(&full, name, f.line, depth + 1)?;
                    (FieldType::Message(i), self.min_size[i])
                }
            };
            let field_min = match f.arity {
                Arity::Single => elem_min,
                Arity::Fixed(n) => elem_min.saturating_mul(n as usize),
                Arity::Bounded(_) | Arity::Unbounded => 4,
            };
            min = min.saturating_add(field_min);
            fields.push(Field {
                name: f.name.clone(),
                ty,
                arity: f.arity,
                string_bound: f.string_bound,
            });
        }
        if fields.is_empty() {
            // ROS 2 serializes an empty message as one uint8 (rosidl adds
            // `structure_needs_at_least_one_member`); it is not a channel value (see the decoder).
            fields.push(Field {
                name: String::new(),
                ty: FieldType::Primitive(Primitive::U8),
                arity: Arity::Single,
                string_bound: None,
            });
            min = 1;
        }
        self.in_progress.pop();
        let i = self.types.len();
        self.types.push(MessageType {
            name: name.to_owned(),
            fields,
        });
        self.min_size.push(min.max(1));
        self.index.insert(name.to_owned(), i);
        Ok(i)
    }
}
