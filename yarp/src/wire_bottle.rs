//! YARP's binary Bottle encoding, with the type tags of YARP 3 and of YARP 4.
//!
//! A Bottle on the wire is `i32 tag`, `i32 count`, then the items. The tag is
//! [`tags::LIST`] (256), plus the tag of the items when they all share one
//! primitive type (a *homogeneous* list): the items are then written without
//! their own tags. Otherwise every item is `i32 tag` followed by its value.
//! All integers are little-endian. A nested list item is written exactly like
//! a top-level Bottle (its tag is the item's tag).
//!
//! | item                 | YARP 3 tag | YARP 4 tag | value                              |
//! |----------------------|------------|------------|------------------------------------|
//! | [`Item::Int8`]       | 32         | 32         | 1 byte                             |
//! | [`Item::Int16`]      | 64         | 64         | 2 bytes                            |
//! | [`Item::Int32`]      | 1          | 1          | 4 bytes                            |
//! | [`Item::Int64`]      | 17         | 17         | 8 bytes                            |
//! | [`Item::Vocab32`]    | 9          | 9          | `u32`                              |
//! | [`Item::Vocab64`]    | (none)     | 18         | `u64`                              |
//! | [`Item::Float32`]    | **128**    | **10**     | `f32`                              |
//! | [`Item::Float64`]    | **10**     | **20**     | `f64`                              |
//! | [`Item::String`]     | 4          | 4          | `i32` length, bytes (no NUL)       |
//! | [`Item::Blob`]       | 12         | 12         | `i32` length, bytes                |
//! | [`Item::List`]       | 256 + sub  | 256 + sub  | `i32` count, items                 |
//! | [`Item::Dict`]       | 768        | 768        | a whole Bottle of `(key value)` lists |
//!
//! Tag 10 means a different type in each version, so the version must be known
//! (it is configured, never guessed).
//!
//! Facts taken from YARP's sources (`libYARP_os/src/yarp/os/impl/Storable.cpp`,
//! `Storable.h`, `Bottle.h`, `Property.cpp`):
//!
//! - Strings have been written without a trailing NUL since March 2015 (YARP
//!   2.3.64), so YARP 3.x and 4.x both write `length` bytes; YARP still strips
//!   one trailing NUL when reading, for older senders, and so does
//!   [`decode_bottle`].
//! - A list is homogeneous only when it is non-empty, all its items have the
//!   same tag and that tag is not a list or dict tag (`subCoder`, "just
//!   optimize primitive types").
//! - A dict item (`StoreDict`) has tag `BOTTLE_TAG_LIST | BOTTLE_TAG_DICT` =
//!   768; its value is what `Property::write` writes: a whole, non-nested Bottle
//!   (list tag, count, items) whose items are `(key value)` lists.

use std::fmt;

use iolite_ports::{Bottle, Value, Vocab};

/// The deepest nesting of lists (and dicts) below the top-level Bottle that
/// [`decode_bottle`] accepts: the items of the top-level Bottle are at depth 0,
/// so `((x))` nests 2 levels.
pub const MAX_DEPTH: usize = 64;

/// The numeric type tags of YARP's Bottle encoding.
pub mod tags {
    /// 8-bit integer (both versions).
    pub const INT8: i32 = 32;
    /// 16-bit integer (both versions).
    pub const INT16: i32 = 64;
    /// 32-bit integer (both versions).
    pub const INT32: i32 = 1;
    /// 64-bit integer (both versions).
    pub const INT64: i32 = 17;
    /// 32-bit vocab (both versions).
    pub const VOCAB32: i32 = 9;
    /// 64-bit vocab (YARP 4 only).
    pub const VOCAB64_V4: i32 = 18;
    /// 32-bit float in YARP 3.
    pub const FLOAT32_V3: i32 = 128;
    /// 64-bit float in YARP 3 (the same number as [`FLOAT32_V4`]).
    pub const FLOAT64_V3: i32 = 10;
    /// 32-bit float in YARP 4 (the same number as [`FLOAT64_V3`]).
    pub const FLOAT32_V4: i32 = 10;
    /// 64-bit float in YARP 4.
    pub const FLOAT64_V4: i32 = 20;
    /// String (both versions).
    pub const STRING: i32 = 4;
    /// Blob (both versions).
    pub const BLOB: i32 = 12;
    /// List (both versions); a homogeneous list adds the items' tag.
    pub const LIST: i32 = 256;
    /// Dict flag (both versions); a dict item's tag is `LIST | DICT`.
    pub const DICT: i32 = 512;
}

// ---------------------------------------------------------------------------
// YarpVersion
// ---------------------------------------------------------------------------

/// Which YARP release's type tags to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(try_from = "u8", into = "u8")]
pub enum YarpVersion {
    /// YARP 3.x: float64 is tag 10, float32 is tag 128, no vocab64.
    #[default]
    V3,
    /// YARP 4.x: float32 is tag 10, float64 is tag 20, vocab64 is tag 18.
    V4,
}

impl YarpVersion {
    /// The major version number: 3 or 4.
    pub fn number(self) -> u8 {
        match self {
            YarpVersion::V3 => 3,
            YarpVersion::V4 => 4,
        }
    }

    /// The tag of a 32-bit float in this version.
    pub fn float32_tag(self) -> i32 {
        match self {
            YarpVersion::V3 => tags::FLOAT32_V3,
            YarpVersion::V4 => tags::FLOAT32_V4,
        }
    }

    /// The tag of a 64-bit float in this version.
    pub fn float64_tag(self) -> i32 {
        match self {
            YarpVersion::V3 => tags::FLOAT64_V3,
            YarpVersion::V4 => tags::FLOAT64_V4,
        }
    }
}

impl fmt::Display for YarpVersion {
    /// `3` or `4`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.number())
    }
}

/// A number that is not a supported YARP major version (3 or 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("unsupported YARP version {0}: expected 3 or 4")]
pub struct UnsupportedYarpVersion(pub u8);

impl TryFrom<u8> for YarpVersion {
    type Error = UnsupportedYarpVersion;

    /// `3` gives [`YarpVersion::V3`], `4` gives [`YarpVersion::V4`].
    fn try_from(n: u8) -> Result<Self, Self::Error> {
        match n {
            3 => Ok(YarpVersion::V3),
            4 => Ok(YarpVersion::V4),
            other => Err(UnsupportedYarpVersion(other)),
        }
    }
}

impl From<YarpVersion> for u8 {
    fn from(v: YarpVersion) -> u8 {
        v.number()
    }
}

// ---------------------------------------------------------------------------
// Item and WireError
// ---------------------------------------------------------------------------

/// One Bottle item as it is on the wire (keeps the width of every number).
#[derive(Debug, Clone, PartialEq)]
pub enum Item {
    /// 8-bit integer.
    Int8(i8),
    /// 16-bit integer.
    Int16(i16),
    /// 32-bit integer (what YARP's `addInt32` and text `42` give).
    Int32(i32),
    /// 64-bit integer.
    Int64(i64),
    /// 32-bit float.
    Float32(f32),
    /// 64-bit float (what YARP's `addFloat64` and text `3.14` give).
    Float64(f64),
    /// 32-bit vocab: up to 4 characters, the first in the lowest byte.
    Vocab32(u32),
    /// 64-bit vocab (YARP 4): up to 8 characters, the first in the lowest
    /// byte. YARP 3 has no such type: [`encode_bottle`] with
    /// [`YarpVersion::V3`] writes it as a vocab32 when the code fits in 32
    /// bits (at most 4 characters), else as a string of its characters.
    Vocab64(u64),
    /// Text. It is written without a NUL; one trailing NUL is stripped when
    /// decoding (older YARP wrote one), so a string that itself ends in NUL
    /// does not survive a round trip unchanged.
    String(String),
    /// Raw bytes.
    Blob(Vec<u8>),
    /// A nested list.
    List(Vec<Item>),
    /// A dict (YARP `Property` inside a Bottle): keys and values, in order.
    Dict(Vec<(String, Item)>),
}

/// Why bytes are not a Bottle or an image.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum WireError {
    /// The bytes end before a value does.
    #[error("truncated: {needed} bytes needed at offset {at}, fewer are left")]
    Truncated {
        /// How many bytes the value (or the values announced by a count) needs.
        needed: usize,
        /// Offset of the value in the input.
        at: usize,
    },
    /// A type tag that this YARP version does not have.
    #[error("unknown type tag {tag} at offset {at}")]
    UnknownTag {
        /// The tag read.
        tag: i32,
        /// Offset of the tag in the input.
        at: usize,
    },
    /// A Bottle that does not start with a list tag.
    #[error("not a Bottle: tag {tag} at offset {at} is not a list tag")]
    NotAList {
        /// The tag read.
        tag: i32,
        /// Offset of the tag in the input.
        at: usize,
    },
    /// Lists nested deeper than [`MAX_DEPTH`].
    #[error("lists nested deeper than {limit} levels at offset {at}")]
    TooDeep {
        /// The limit ([`MAX_DEPTH`]).
        limit: usize,
        /// Offset of the list that is too deep.
        at: usize,
    },
    /// A negative length or count.
    #[error("invalid length or count {length} at offset {at}")]
    BadLength {
        /// The value read.
        length: i64,
        /// Offset of the length in the input.
        at: usize,
    },
    /// A string that is not UTF-8.
    #[error("string at offset {at} is not valid UTF-8")]
    BadUtf8 {
        /// Offset of the string's bytes in the input.
        at: usize,
    },
    /// A dict whose entries are not `(key value)` lists.
    #[error("malformed dict at offset {at}: {reason}")]
    BadDict {
        /// What is wrong.
        reason: &'static str,
        /// Offset of the offending entry (or of the dict) in the input.
        at: usize,
    },
    /// The bytes are not an image header.
    #[error("not an image: {0}")]
    NotAnImage(String),
    /// An image header that is inconsistent, or image data that cannot be
    /// encoded.
    #[error("bad image: {0}")]
    BadImage(String),
    /// An image pixel code that is not supported.
    #[error("unsupported pixel code [{0}]")]
    UnsupportedPixel(String),
}

// ---------------------------------------------------------------------------
// Encoding
// ---------------------------------------------------------------------------

/// Appends a whole top-level Bottle holding `items` (list tag, count, items)
/// to `out`, with the tags of `version`.
///
/// Lists whose items all have the same primitive tag are written in YARP's
/// homogeneous form (tag 256 + item tag, items without tags), like YARP does,
/// the top level included. Lengths and counts beyond `i32::MAX` cannot be
/// represented and are clamped. Nesting is not limited here, but
/// [`decode_bottle`] rejects more than [`MAX_DEPTH`] levels.
pub fn encode_bottle(items: &[Item], version: YarpVersion, out: &mut Vec<u8>) {
    write_list(items, version, out);
}

/// The tag `item` is written with in `version`.
fn item_tag(item: &Item, version: YarpVersion) -> i32 {
    match item {
        Item::Int8(_) => tags::INT8,
        Item::Int16(_) => tags::INT16,
        Item::Int32(_) => tags::INT32,
        Item::Int64(_) => tags::INT64,
        Item::Float32(_) => version.float32_tag(),
        Item::Float64(_) => version.float64_tag(),
        Item::Vocab32(_) => tags::VOCAB32,
        Item::Vocab64(code) => match version {
            YarpVersion::V4 => tags::VOCAB64_V4,
            YarpVersion::V3 if u32::try_from(*code).is_ok() => tags::VOCAB32,
            YarpVersion::V3 => tags::STRING,
        },
        Item::String(_) => tags::STRING,
        Item::Blob(_) => tags::BLOB,
        Item::List(items) => tags::LIST + sub_code(items, version),
        Item::Dict(_) => tags::LIST | tags::DICT,
    }
}

/// The shared primitive tag of `items`, or 0 when they are empty, mixed, or
/// lists/dicts (YARP's `subCoder`).
fn sub_code(items: &[Item], version: YarpVersion) -> i32 {
    let Some((first, rest)) = items.split_first() else {
        return 0;
    };
    let tag = item_tag(first, version);
    if tag & (tags::LIST | tags::DICT) != 0 {
        return 0;
    }
    if rest.iter().all(|i| item_tag(i, version) == tag) {
        tag
    } else {
        0
    }
}

/// Writes a length or count, clamped to `i32::MAX`.
fn put_len(n: usize, out: &mut Vec<u8>) {
    out.extend_from_slice(&i32::try_from(n).unwrap_or(i32::MAX).to_le_bytes());
}

/// Writes a length-prefixed byte string (at most `i32::MAX` bytes of it).
fn put_bytes(bytes: &[u8], out: &mut Vec<u8>) {
    let n = bytes.len().min(i32::MAX as usize);
    put_len(n, out);
    out.extend_from_slice(&bytes[..n]);
}

/// Writes a list (tag, count, items) as a top-level Bottle or a nested item.
fn write_list(items: &[Item], version: YarpVersion, out: &mut Vec<u8>) {
    let sub = sub_code(items, version);
    out.extend_from_slice(&(tags::LIST + sub).to_le_bytes());
    write_list_body(items, sub != 0, version, out);
}

/// Writes a list's count and items (with their tags unless `homogeneous`).
fn write_list_body(items: &[Item], homogeneous: bool, version: YarpVersion, out: &mut Vec<u8>) {
    let n = items.len().min(i32::MAX as usize);
    put_len(n, out);
    for item in &items[..n] {
        if homogeneous {
            write_value(item, version, out);
        } else {
            write_item(item, version, out);
        }
    }
}

/// Writes one item with its tag.
fn write_item(item: &Item, version: YarpVersion, out: &mut Vec<u8>) {
    match item {
        // A list's value is its count and items; its tag carries the subtype.
        Item::List(items) => write_list(items, version, out),
        _ => {
            out.extend_from_slice(&item_tag(item, version).to_le_bytes());
            write_value(item, version, out);
        }
    }
}

/// Writes one item's value (without its tag; for a list: count and items).
fn write_value(item: &Item, version: YarpVersion, out: &mut Vec<u8>) {
    match item {
        Item::Int8(x) => out.extend_from_slice(&x.to_le_bytes()),
        Item::Int16(x) => out.extend_from_slice(&x.to_le_bytes()),
        Item::Int32(x) => out.extend_from_slice(&x.to_le_bytes()),
        Item::Int64(x) => out.extend_from_slice(&x.to_le_bytes()),
        Item::Float32(x) => out.extend_from_slice(&x.to_le_bytes()),
        Item::Float64(x) => out.extend_from_slice(&x.to_le_bytes()),
        Item::Vocab32(x) => out.extend_from_slice(&x.to_le_bytes()),
        Item::Vocab64(code) => match version {
            YarpVersion::V4 => out.extend_from_slice(&code.to_le_bytes()),
            YarpVersion::V3 => match u32::try_from(*code) {
                Ok(small) => out.extend_from_slice(&small.to_le_bytes()),
                Err(_) => put_bytes(&vocab64_bytes(*code), out),
            },
        },
        Item::String(s) => put_bytes(s.as_bytes(), out),
        Item::Blob(b) => put_bytes(b, out),
        Item::List(items) => {
            let sub = sub_code(items, version);
            write_list_body(items, sub != 0, version, out);
        }
        Item::Dict(entries) => {
            // `Property::write`: a whole Bottle of `(key value)` lists.
            let n = entries.len().min(i32::MAX as usize);
            out.extend_from_slice(&tags::LIST.to_le_bytes());
            put_len(n, out);
            for (key, value) in &entries[..n] {
                let pair_homogeneous = item_tag(value, version) == tags::STRING;
                let pair_tag = if pair_homogeneous {
                    tags::LIST + tags::STRING
                } else {
                    tags::LIST
                };
                out.extend_from_slice(&pair_tag.to_le_bytes());
                put_len(2, out);
                if pair_homogeneous {
                    put_bytes(key.as_bytes(), out);
                    write_value(value, version, out);
                } else {
                    out.extend_from_slice(&tags::STRING.to_le_bytes());
                    put_bytes(key.as_bytes(), out);
                    write_item(value, version, out);
                }
            }
        }
    }
}

/// The characters of a vocab64 (the bytes before the first NUL).
fn vocab64_bytes(code: u64) -> Vec<u8> {
    code.to_le_bytes()
        .into_iter()
        .take_while(|&b| b != 0)
        .collect()
}

/// The text of a vocab64 (its characters; bytes that are not UTF-8 are
/// replaced).
pub fn vocab64_text(code: u64) -> String {
    String::from_utf8_lossy(&vocab64_bytes(code)).into_owned()
}

/// The code of a vocab64 spelled by `text` (at most 8 bytes, first in the
/// lowest byte), or `None` if `text` is longer than 8 bytes.
pub fn vocab64_code(text: &str) -> Option<u64> {
    let bytes = text.as_bytes();
    if bytes.len() > 8 {
        return None;
    }
    Some(
        bytes
            .iter()
            .enumerate()
            .fold(0u64, |acc, (i, &b)| acc | (u64::from(b) << (8 * i))),
    )
}

// ---------------------------------------------------------------------------
// Decoding
// ---------------------------------------------------------------------------

/// Reads little-endian values from a byte slice, never past its end.
struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn remaining(&self) -> usize {
        self.bytes.len() - self.pos
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], WireError> {
        if n > self.remaining() {
            return Err(WireError::Truncated {
                needed: n,
                at: self.pos,
            });
        }
        let s = &self.bytes[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], WireError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    fn i32(&mut self) -> Result<i32, WireError> {
        Ok(i32::from_le_bytes(self.array()?))
    }

    /// A non-negative `i32` length or count.
    fn len(&mut self) -> Result<usize, WireError> {
        let at = self.pos;
        let n = self.i32()?;
        usize::try_from(n).map_err(|_| WireError::BadLength {
            length: n.into(),
            at,
        })
    }

    /// A length-prefixed byte string; the offset of its bytes and the bytes.
    fn bytes(&mut self) -> Result<(usize, &'a [u8]), WireError> {
        let n = self.len()?;
        let at = self.pos;
        Ok((at, self.take(n)?))
    }
}

/// Parses one top-level Bottle from the start of `bytes`, with the tags of
/// `version`; returns its items and how many bytes it took (the bytes after
/// it, e.g. the `YA 0 RP` acknowledgement after an RPC reply, are left).
///
/// # Errors
///
/// A [`WireError`] when the bytes are not a Bottle: truncated, an unknown tag,
/// a negative length, lists nested deeper than [`MAX_DEPTH`], a string that is
/// not UTF-8, a malformed dict. Counts and lengths are checked against the
/// bytes left before anything is allocated. Every proper prefix of a valid
/// Bottle gives [`WireError::Truncated`], so a reader of a stream can tell
/// "wait for more bytes" from "not a Bottle".
pub fn decode_bottle(bytes: &[u8], version: YarpVersion) -> Result<(Vec<Item>, usize), WireError> {
    let mut r = Reader { bytes, pos: 0 };
    let items = read_bottle(&mut r, version, 0)?;
    Ok((items, r.pos))
}

/// The subtype of a list tag (0 for a plain list), or `None` if `tag` is not a
/// list tag with a valid primitive subtype in `version`.
fn list_sub(tag: i32, version: YarpVersion) -> Option<i32> {
    if tag & tags::LIST == 0 || tag & tags::DICT != 0 {
        return None;
    }
    let sub = tag & !tags::LIST;
    (sub == 0 || min_value_len(sub, version).is_some()).then_some(sub)
}

/// The fewest bytes a value with primitive tag `tag` takes without its tag, or
/// `None` if `tag` is not a primitive tag of `version`.
fn min_value_len(tag: i32, version: YarpVersion) -> Option<usize> {
    match (tag, version) {
        (tags::INT8, _) => Some(1),
        (tags::INT16, _) => Some(2),
        (tags::INT32 | tags::VOCAB32 | tags::STRING | tags::BLOB, _) => Some(4),
        (tags::INT64, _) => Some(8),
        (tags::FLOAT32_V3, YarpVersion::V3) => Some(4),
        (tags::FLOAT64_V3, YarpVersion::V3) => Some(8),
        (tags::FLOAT32_V4, YarpVersion::V4) => Some(4),
        (tags::FLOAT64_V4 | tags::VOCAB64_V4, YarpVersion::V4) => Some(8),
        _ => None,
    }
}

/// Reads a whole Bottle: list tag, count, items. `depth` is the nesting level
/// of the Bottle's items.
fn read_bottle(
    r: &mut Reader<'_>,
    version: YarpVersion,
    depth: usize,
) -> Result<Vec<Item>, WireError> {
    let at = r.pos;
    let tag = r.i32()?;
    let sub = list_sub(tag, version).ok_or(WireError::NotAList { tag, at })?;
    read_list_body(r, sub, version, depth)
}

/// Reads a list's count and items; `sub` is the items' shared tag or 0.
fn read_list_body(
    r: &mut Reader<'_>,
    sub: i32,
    version: YarpVersion,
    depth: usize,
) -> Result<Vec<Item>, WireError> {
    let count = r.len()?;
    // Every item takes at least this many bytes: refuse counts the input
    // cannot hold before allocating anything.
    let min = if sub == 0 {
        4
    } else {
        min_value_len(sub, version).unwrap_or(4)
    };
    let needed = count.saturating_mul(min);
    if needed > r.remaining() {
        return Err(WireError::Truncated { needed, at: r.pos });
    }
    let mut items = Vec::with_capacity(count.min(1024));
    for _ in 0..count {
        let item = if sub == 0 {
            let tag_at = r.pos;
            let tag = r.i32()?;
            read_value(r, tag, tag_at, version, depth)?
        } else {
            read_value(r, sub, r.pos, version, depth)?
        };
        items.push(item);
    }
    Ok(items)
}

/// Reads the value of an item with tag `tag` (read at `tag_at`), at nesting
/// level `depth`.
fn read_value(
    r: &mut Reader<'_>,
    tag: i32,
    tag_at: usize,
    version: YarpVersion,
    depth: usize,
) -> Result<Item, WireError> {
    let item = match (tag, version) {
        (tags::INT8, _) => Item::Int8(i8::from_le_bytes(r.array()?)),
        (tags::INT16, _) => Item::Int16(i16::from_le_bytes(r.array()?)),
        (tags::INT32, _) => Item::Int32(i32::from_le_bytes(r.array()?)),
        (tags::INT64, _) => Item::Int64(i64::from_le_bytes(r.array()?)),
        (tags::VOCAB32, _) => Item::Vocab32(u32::from_le_bytes(r.array()?)),
        (tags::FLOAT32_V3, YarpVersion::V3) | (tags::FLOAT32_V4, YarpVersion::V4) => {
            Item::Float32(f32::from_le_bytes(r.array()?))
        }
        (tags::FLOAT64_V3, YarpVersion::V3) | (tags::FLOAT64_V4, YarpVersion::V4) => {
            Item::Float64(f64::from_le_bytes(r.array()?))
        }
        (tags::VOCAB64_V4, YarpVersion::V4) => Item::Vocab64(u64::from_le_bytes(r.array()?)),
        (tags::STRING, _) => {
            let (at, bytes) = r.bytes()?;
            Item::String(string_from(bytes, at)?)
        }
        (tags::BLOB, _) => Item::Blob(r.bytes()?.1.to_vec()),
        // YARP writes `LIST | DICT`; its reader takes any group tag with the
        // dict bit as a dict.
        (tags::DICT | 768, _) => {
            if depth >= MAX_DEPTH {
                return Err(WireError::TooDeep {
                    limit: MAX_DEPTH,
                    at: tag_at,
                });
            }
            read_dict(r, version, depth + 1)?
        }
        _ => {
            let sub = list_sub(tag, version).ok_or(WireError::UnknownTag { tag, at: tag_at })?;
            if depth >= MAX_DEPTH {
                return Err(WireError::TooDeep {
                    limit: MAX_DEPTH,
                    at: tag_at,
                });
            }
            Item::List(read_list_body(r, sub, version, depth + 1)?)
        }
    };
    Ok(item)
}

/// A string's text: one trailing NUL (written by YARP before 2015) stripped.
fn string_from(bytes: &[u8], at: usize) -> Result<String, WireError> {
    let bytes = bytes.strip_suffix(&[0]).unwrap_or(bytes);
    std::str::from_utf8(bytes)
        .map(str::to_owned)
        .map_err(|_| WireError::BadUtf8 { at })
}

/// Reads a dict's value: a whole Bottle of `(key value)` lists. A list of
/// more than two items gives the key and a list of the rest (as YARP's
/// `Property` reads it).
fn read_dict(r: &mut Reader<'_>, version: YarpVersion, depth: usize) -> Result<Item, WireError> {
    let at = r.pos;
    let entries = read_bottle(r, version, depth)?;
    let mut out = Vec::with_capacity(entries.len());
    for entry in entries {
        let Item::List(mut pair) = entry else {
            return Err(WireError::BadDict {
                reason: "an entry is not a (key value) list",
                at,
            });
        };
        if pair.len() < 2 {
            return Err(WireError::BadDict {
                reason: "an entry has no value",
                at,
            });
        }
        let rest = pair.split_off(1);
        let key = match pair.pop() {
            Some(Item::String(s)) => s,
            Some(Item::Vocab32(c)) => vocab64_text(c.into()),
            Some(Item::Vocab64(c)) => vocab64_text(c),
            Some(Item::Int8(i)) => i.to_string(),
            Some(Item::Int16(i)) => i.to_string(),
            Some(Item::Int32(i)) => i.to_string(),
            Some(Item::Int64(i)) => i.to_string(),
            _ => {
                return Err(WireError::BadDict {
                    reason: "an entry's key is not a string",
                    at,
                });
            }
        };
        let value = if rest.len() == 1 {
            rest.into_iter().next().unwrap_or(Item::List(Vec::new()))
        } else {
            Item::List(rest)
        };
        out.push((key, value));
    }
    Ok(Item::Dict(out))
}

// ---------------------------------------------------------------------------
// Conversion to and from iolite's Bottle
// ---------------------------------------------------------------------------

/// The wire items of an iolite [`Bottle`]: integers become [`Item::Int32`]
/// when they fit, else [`Item::Int64`]; floats [`Item::Float64`]; vocabs
/// [`Item::Vocab32`]; strings, blobs and lists stay what they are.
pub fn items_from_bottle(bottle: &Bottle) -> Vec<Item> {
    bottle.iter().map(item_from_value).collect()
}

/// The wire item of one iolite [`Value`].
fn item_from_value(value: &Value) -> Item {
    match value {
        Value::Int(i) => match i32::try_from(*i) {
            Ok(small) => Item::Int32(small),
            Err(_) => Item::Int64(*i),
        },
        Value::Float(x) => Item::Float64(*x),
        Value::String(s) => Item::String(s.clone()),
        Value::Vocab(v) => Item::Vocab32(v.code()),
        Value::List(b) => Item::List(items_from_bottle(b)),
        Value::Blob(b) => Item::Blob(b.clone()),
    }
}

/// An iolite [`Bottle`] of wire items: every integer becomes a
/// [`Value::Int`], every float a [`Value::Float`] (a float32 widened), a
/// vocab32 a [`Value::Vocab`] (or a [`Value::Int`] of its code when the code
/// is not a valid iolite vocab), a vocab64 a [`Value::Vocab`] when it is a
/// valid vocab of at most 4 characters, else a [`Value::String`] of its
/// characters, and a dict a list of `(key value)` lists.
pub fn items_to_bottle(items: &[Item]) -> Bottle {
    items.iter().map(value_from_item).collect()
}

/// The iolite value of one wire item.
fn value_from_item(item: &Item) -> Value {
    match item {
        Item::Int8(i) => Value::Int((*i).into()),
        Item::Int16(i) => Value::Int((*i).into()),
        Item::Int32(i) => Value::Int((*i).into()),
        Item::Int64(i) => Value::Int(*i),
        Item::Float32(x) => Value::Float((*x).into()),
        Item::Float64(x) => Value::Float(*x),
        Item::Vocab32(c) => match Vocab::from_code(*c) {
            Ok(v) => Value::Vocab(v),
            Err(_) => Value::Int((*c).into()),
        },
        Item::Vocab64(c) => match u32::try_from(*c)
            .ok()
            .and_then(|c| Vocab::from_code(c).ok())
        {
            Some(v) => Value::Vocab(v),
            None => Value::String(vocab64_text(*c)),
        },
        Item::String(s) => Value::String(s.clone()),
        Item::Blob(b) => Value::Blob(b.clone()),
        Item::List(items) => Value::List(items_to_bottle(items)),
        Item::Dict(entries) => Value::List(
            entries
                .iter()
                .map(|(k, v)| Value::keyed(k, value_from_item(v)))
                .collect(),
        ),
    }
}

// ---------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------

#[cfg(test)]
#[allow(clippy::approx_constant)] // 3.14 is the value in the traces, not π
mod tests {
    use super::*;

    /// Payload of the first message of `traces/data_w_to_r.log` (YARP 4.0):
    /// `42 3.14 "hello world" (1 2 (nested list)) [vocb] {1 2 255}`.
    const TRACE_SIX: [u8; 116] = [
        0x00, 0x01, 0x00, 0x00, 0x06, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x2a, 0x00, 0x00,
        0x00, 0x14, 0x00, 0x00, 0x00, 0x1f, 0x85, 0xeb, 0x51, 0xb8, 0x1e, 0x09, 0x40, 0x04, 0x00,
        0x00, 0x00, 0x0b, 0x00, 0x00, 0x00, 0x68, 0x65, 0x6c, 0x6c, 0x6f, 0x20, 0x77, 0x6f, 0x72,
        0x6c, 0x64, 0x00, 0x01, 0x00, 0x00, 0x03, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01,
        0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x04, 0x01, 0x00, 0x00,
        0x02, 0x00, 0x00, 0x00, 0x06, 0x00, 0x00, 0x00, 0x6e, 0x65, 0x73, 0x74, 0x65, 0x64, 0x04,
        0x00, 0x00, 0x00, 0x6c, 0x69, 0x73, 0x74, 0x09, 0x00, 0x00, 0x00, 0x76, 0x6f, 0x63, 0x62,
        0x0c, 0x00, 0x00, 0x00, 0x03, 0x00, 0x00, 0x00, 0x01, 0x02, 0xff,
    ];

    /// Payload of the second message of `traces/data_w_to_r.log`: `second
    /// message`, a homogeneous top-level Bottle of strings.
    const TRACE_SECOND: [u8; 29] = [
        0x04, 0x01, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x06, 0x00, 0x00, 0x00, 0x73, 0x65, 0x63,
        0x6f, 0x6e, 0x64, 0x07, 0x00, 0x00, 0x00, 0x6d, 0x65, 0x73, 0x73, 0x61, 0x67, 0x65,
    ];

    /// Payload of the Bottle of `traces/data_img_to_r.log` (YARP 4.0): `42
    /// 1099511627776 1.5 3.14 hi [ok] [abcde] [xy] (1 2)`.
    const TRACE_NINE: [u8; 102] = [
        0x00, 0x01, 0x00, 0x00, 0x09, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x2a, 0x00, 0x00,
        0x00, 0x11, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x0a, 0x00,
        0x00, 0x00, 0x00, 0x00, 0xc0, 0x3f, 0x14, 0x00, 0x00, 0x00, 0x1f, 0x85, 0xeb, 0x51, 0xb8,
        0x1e, 0x09, 0x40, 0x04, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00, 0x68, 0x69, 0x09, 0x00,
        0x00, 0x00, 0x6f, 0x6b, 0x00, 0x00, 0x12, 0x00, 0x00, 0x00, 0x61, 0x62, 0x63, 0x64, 0x65,
        0x00, 0x00, 0x00, 0x09, 0x00, 0x00, 0x00, 0x78, 0x79, 0x00, 0x00, 0x01, 0x01, 0x00, 0x00,
        0x02, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x02, 0x00, 0x00, 0x00,
    ];

    /// The server's reply in `traces/rpc.log` (YARP 4.0): the raw Bottle `ping
    /// 1 2.5 str` (51 bytes, the same as the request's payload), then the tcp
    /// acknowledgement `YA 0 RP`.
    const TRACE_RPC_REPLY: [u8; 59] = [
        0x00, 0x01, 0x00, 0x00, 0x04, 0x00, 0x00, 0x00, 0x04, 0x00, 0x00, 0x00, 0x04, 0x00, 0x00,
        0x00, 0x70, 0x69, 0x6e, 0x67, 0x01, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x14, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x04, 0x40, 0x04, 0x00, 0x00, 0x00, 0x03,
        0x00, 0x00, 0x00, 0x73, 0x74, 0x72, 0x59, 0x41, 0x00, 0x00, 0x00, 0x00, 0x52, 0x50,
    ];

    fn vocab(s: &str) -> u32 {
        Vocab::new(s).unwrap().code()
    }

    fn encode(items: &[Item], version: YarpVersion) -> Vec<u8> {
        let mut out = Vec::new();
        encode_bottle(items, version, &mut out);
        out
    }

    fn six_items() -> Vec<Item> {
        vec![
            Item::Int32(42),
            Item::Float64(3.14),
            Item::String("hello world".into()),
            Item::List(vec![
                Item::Int32(1),
                Item::Int32(2),
                Item::List(vec![
                    Item::String("nested".into()),
                    Item::String("list".into()),
                ]),
            ]),
            Item::Vocab32(vocab("vocb")),
            Item::Blob(vec![1, 2, 255]),
        ]
    }

    #[test]
    fn trace_six_items_decode_and_reencode() {
        let (items, used) = decode_bottle(&TRACE_SIX, YarpVersion::V4).unwrap();
        assert_eq!(used, TRACE_SIX.len());
        assert_eq!(items, six_items());
        assert_eq!(encode(&items, YarpVersion::V4), TRACE_SIX);
    }

    #[test]
    fn trace_homogeneous_top_level() {
        let (items, used) = decode_bottle(&TRACE_SECOND, YarpVersion::V4).unwrap();
        assert_eq!(used, TRACE_SECOND.len());
        assert_eq!(
            items,
            vec![
                Item::String("second".into()),
                Item::String("message".into())
            ]
        );
        assert_eq!(encode(&items, YarpVersion::V4), TRACE_SECOND);
        // Strings have the same tag in YARP 3.
        assert_eq!(encode(&items, YarpVersion::V3), TRACE_SECOND);
    }

    #[test]
    fn trace_nine_items_decode_and_reencode() {
        let (items, used) = decode_bottle(&TRACE_NINE, YarpVersion::V4).unwrap();
        assert_eq!(used, TRACE_NINE.len());
        let expected = vec![
            Item::Int32(42),
            Item::Int64(1 << 40),
            Item::Float32(1.5),
            Item::Float64(3.14),
            Item::String("hi".into()),
            Item::Vocab32(vocab("ok")),
            Item::Vocab64(vocab64_code("abcde").unwrap()),
            Item::Vocab32(vocab("xy")),
            Item::List(vec![Item::Int32(1), Item::Int32(2)]),
        ];
        assert_eq!(items, expected);
        assert_eq!(encode(&items, YarpVersion::V4), TRACE_NINE);
        assert_eq!(vocab64_text(vocab64_code("abcde").unwrap()), "abcde");
        // The same bytes are not a YARP 3 Bottle: there tag 10 is a float64,
        // which swallows the next tag, and what follows is no tag at all.
        assert!(matches!(
            decode_bottle(&TRACE_NINE, YarpVersion::V3),
            Err(WireError::UnknownTag { at: 40, .. })
        ));
    }

    #[test]
    fn trace_rpc_reply_end_found_by_parsing() {
        let (items, used) = decode_bottle(&TRACE_RPC_REPLY, YarpVersion::V4).unwrap();
        assert_eq!(used, 51);
        assert_eq!(&TRACE_RPC_REPLY[used..], b"YA\0\0\0\0RP");
        assert_eq!(
            items,
            vec![
                Item::String("ping".into()),
                Item::Int32(1),
                Item::Float64(2.5),
                Item::String("str".into()),
            ]
        );
        assert_eq!(encode(&items, YarpVersion::V4), TRACE_RPC_REPLY[..51]);
        let bottle = items_to_bottle(&items);
        assert_eq!(bottle.to_string(), "ping 1 2.5 str");
    }

    fn every_variant() -> Vec<Item> {
        vec![
            Item::Int8(-5),
            Item::Int16(-3000),
            Item::Int32(-70000),
            Item::Int64(-(1 << 40)),
            Item::Float32(1.25),
            Item::Float64(-2.5e100),
            Item::Vocab32(vocab("ack")),
            Item::String("héllo".into()),
            Item::String(String::new()),
            Item::Blob(vec![0, 1, 2, 255]),
            Item::Blob(Vec::new()),
            Item::List(Vec::new()),
            Item::List(vec![Item::Int8(1), Item::Int8(2), Item::Int8(3)]),
            Item::List(vec![Item::Int16(1), Item::Int16(-2)]),
            Item::List(vec![Item::Float32(0.5), Item::Float32(1.5)]),
            Item::List(vec![Item::Float64(0.5), Item::Float64(1.5)]),
            Item::List(vec![Item::Int64(5), Item::Int64(6)]),
            Item::List(vec![Item::Vocab32(vocab("a")), Item::Vocab32(vocab("bc"))]),
            Item::List(vec![Item::Blob(vec![1]), Item::Blob(vec![2, 3])]),
            Item::List(vec![
                Item::List(vec![Item::Int32(1)]),
                Item::List(vec![Item::String("x".into())]),
            ]),
            Item::Dict(vec![
                ("a".into(), Item::Int32(1)),
                ("name".into(), Item::String("value".into())),
                (
                    "l".into(),
                    Item::List(vec![Item::Float64(1.0), Item::Int32(2)]),
                ),
                (
                    "inner".into(),
                    Item::Dict(vec![("x".into(), Item::Float32(2.0))]),
                ),
            ]),
            Item::Dict(Vec::new()),
        ]
    }

    #[test]
    fn round_trip_every_variant_both_versions() {
        for version in [YarpVersion::V3, YarpVersion::V4] {
            let items = every_variant();
            let bytes = encode(&items, version);
            let (back, used) = decode_bottle(&bytes, version).unwrap();
            assert_eq!(used, bytes.len());
            assert_eq!(back, items, "{version:?}");
            // Each item alone, and as a homogeneous top level of two.
            for item in &items {
                for list in [vec![item.clone()], vec![item.clone(), item.clone()]] {
                    let bytes = encode(&list, version);
                    assert_eq!(decode_bottle(&bytes, version).unwrap(), (list, bytes.len()));
                }
            }
        }
        let v64 = vec![Item::Vocab64(vocab64_code("abcdefgh").unwrap())];
        let bytes = encode(&v64, YarpVersion::V4);
        assert_eq!(decode_bottle(&bytes, YarpVersion::V4).unwrap().0, v64);
    }

    #[test]
    fn vocab64_in_yarp3() {
        let short = Item::Vocab64(vocab64_code("ok").unwrap());
        let long = Item::Vocab64(vocab64_code("abcde").unwrap());
        let bytes = encode(&[short, long], YarpVersion::V3);
        let (back, _) = decode_bottle(&bytes, YarpVersion::V3).unwrap();
        assert_eq!(
            back,
            vec![Item::Vocab32(vocab("ok")), Item::String("abcde".into())]
        );
    }

    #[test]
    fn tag_10_depends_on_version() {
        let bytes = [
            0x00, 0x01, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x0a, 0x00, 0x00, 0x00, 0x00, 0x00,
            0x00, 0x00, 0x00, 0x00, 0xf8, 0x3f,
        ];
        // YARP 3: a float64 1.5.
        assert_eq!(
            decode_bottle(&bytes, YarpVersion::V3).unwrap(),
            (vec![Item::Float64(1.5)], 20)
        );
        // YARP 4: a float32 (0.0 from the first four bytes), 4 bytes left.
        assert_eq!(
            decode_bottle(&bytes, YarpVersion::V4).unwrap(),
            (vec![Item::Float32(0.0)], 16)
        );
        // A single item is a homogeneous list (YARP's `subCoder`): the item's
        // tag goes into the list tag.
        let mut homogeneous = (256i32 + 10).to_le_bytes().to_vec();
        homogeneous.extend_from_slice(&bytes[4..8]);
        homogeneous.extend_from_slice(&bytes[12..]);
        assert_eq!(encode(&[Item::Float64(1.5)], YarpVersion::V3), homogeneous);
        let mixed = [Item::Float64(1.5), Item::Int32(0)];
        assert_eq!(encode(&mixed, YarpVersion::V3)[8..20], bytes[8..20]);
        let f32_v3 = encode(&[Item::Float32(1.5)], YarpVersion::V3);
        assert_eq!(&f32_v3[..4], &(256i32 + 128).to_le_bytes());
        let f64_v4 = encode(&[Item::Float64(1.5)], YarpVersion::V4);
        assert_eq!(&f64_v4[..4], &(256i32 + 20).to_le_bytes());
        let f32_v4 = encode(&[Item::Float32(1.5)], YarpVersion::V4);
        assert_eq!(&f32_v4[..4], &(256i32 + 10).to_le_bytes());
    }

    #[test]
    fn dict_layout() {
        let dict = vec![Item::Dict(vec![("k".into(), Item::Int32(7))])];
        let bytes = encode(&dict, YarpVersion::V4);
        let mut expected = Vec::new();
        for x in [256, 1, 768, 256, 1, 256, 2, 4, 1] {
            expected.extend_from_slice(&i32::to_le_bytes(x));
        }
        expected.push(b'k');
        for x in [1, 7] {
            expected.extend_from_slice(&i32::to_le_bytes(x));
        }
        assert_eq!(bytes, expected);
        // An entry of three items is a key and a list of the rest.
        let mut three = Vec::new();
        encode_bottle(
            &[Item::List(vec![
                Item::String("k".into()),
                Item::Int32(1),
                Item::Int32(2),
            ])],
            YarpVersion::V4,
            &mut three,
        );
        let mut bytes = Vec::new();
        for x in [256, 1, 768] {
            bytes.extend_from_slice(&i32::to_le_bytes(x));
        }
        bytes.extend_from_slice(&three);
        assert_eq!(
            decode_bottle(&bytes, YarpVersion::V4).unwrap().0,
            vec![Item::Dict(vec![(
                "k".into(),
                Item::List(vec![Item::Int32(1), Item::Int32(2)])
            )])]
        );
        // A dict whose entries are not lists is an error.
        let mut bad = Vec::new();
        for x in [256, 1, 768, 257, 1, 5] {
            bad.extend_from_slice(&i32::to_le_bytes(x));
        }
        assert!(matches!(
            decode_bottle(&bad, YarpVersion::V4),
            Err(WireError::BadDict { .. })
        ));
    }

    #[test]
    fn trailing_nul_is_stripped() {
        let mut bytes = Vec::new();
        for x in [256, 1, 4, 3] {
            bytes.extend_from_slice(&i32::to_le_bytes(x));
        }
        bytes.extend_from_slice(b"hi\0");
        let (items, _) = decode_bottle(&bytes, YarpVersion::V3).unwrap();
        assert_eq!(items, vec![Item::String("hi".into())]);
    }

    #[test]
    fn iolite_bottle_conversion() {
        let bottle = Bottle::parse("[ack] 1 5000000000 2.5 hi (1 (x)) {1 2}").unwrap();
        let items = items_from_bottle(&bottle);
        assert_eq!(
            items,
            vec![
                Item::Vocab32(vocab("ack")),
                Item::Int32(1),
                Item::Int64(5_000_000_000),
                Item::Float64(2.5),
                Item::String("hi".into()),
                Item::List(vec![
                    Item::Int32(1),
                    Item::List(vec![Item::String("x".into())])
                ]),
                Item::Blob(vec![1, 2]),
            ]
        );
        assert_eq!(items_to_bottle(&items), bottle);

        let wide = vec![
            Item::Int8(1),
            Item::Int16(2),
            Item::Float32(0.5),
            Item::Vocab32(0xffff_ffff),
            Item::Vocab64(vocab64_code("ok").unwrap()),
            Item::Vocab64(vocab64_code("abcde").unwrap()),
            Item::Dict(vec![("a".into(), Item::Int32(1))]),
        ];
        assert_eq!(
            items_to_bottle(&wide).to_string(),
            "1 2 0.5 4294967295 [ok] abcde ((a 1))"
        );
    }

    #[test]
    fn version_numbers_and_serde() {
        assert_eq!(YarpVersion::default(), YarpVersion::V3);
        assert_eq!(YarpVersion::V3.number(), 3);
        assert_eq!(u8::from(YarpVersion::V4), 4);
        assert_eq!(YarpVersion::try_from(4), Ok(YarpVersion::V4));
        let err = YarpVersion::try_from(5).unwrap_err();
        assert!(err.to_string().contains('5'));
    }

    #[test]
    fn every_truncation_is_an_error() {
        let mut all = vec![
            TRACE_SIX.to_vec(),
            TRACE_NINE.to_vec(),
            TRACE_SECOND.to_vec(),
        ];
        all.push(encode(&every_variant(), YarpVersion::V4));
        for bytes in &all {
            for n in 0..bytes.len() {
                // Always `Truncated`, so a reader knows to wait for more bytes.
                assert!(
                    matches!(
                        decode_bottle(&bytes[..n], YarpVersion::V4),
                        Err(WireError::Truncated { .. })
                    ),
                    "prefix of {n} bytes"
                );
            }
        }
        let v3 = encode(&every_variant(), YarpVersion::V3);
        for n in 0..v3.len() {
            assert!(matches!(
                decode_bottle(&v3[..n], YarpVersion::V3),
                Err(WireError::Truncated { .. })
            ));
        }
    }

    /// A small deterministic generator (Knuth's MMIX LCG).
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> u64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            self.0 >> 33
        }
    }

    #[test]
    fn random_bytes_never_panic() {
        let mut rng = Lcg(0x1234_5678);
        let mut bytes = Vec::new();
        for round in 0..20_000 {
            bytes.clear();
            let len = (rng.next() % 200) as usize;
            // Start half the inputs with a list tag so the parser goes deeper.
            if round % 2 == 0 {
                bytes.extend_from_slice(&[0x00, 0x01, 0x00, 0x00]);
                bytes.extend_from_slice(&((rng.next() % 8) as i32).to_le_bytes());
            }
            for _ in 0..len {
                // Bias towards small bytes so that tags and lengths are valid.
                let b = if rng.next().is_multiple_of(3) {
                    (rng.next() % 256) as u8
                } else {
                    [0, 1, 4, 9, 10, 12, 17, 18, 20, 32, 64, 128, 2, 3][(rng.next() % 14) as usize]
                };
                bytes.push(b);
            }
            for version in [YarpVersion::V3, YarpVersion::V4] {
                let _ = decode_bottle(&bytes, version);
            }
        }
        // Mutations of valid messages.
        let valid = encode(&every_variant(), YarpVersion::V4);
        for _ in 0..20_000 {
            let mut m = valid.clone();
            for _ in 0..1 + rng.next() % 4 {
                let i = (rng.next() as usize) % m.len();
                m[i] = (rng.next() % 256) as u8;
            }
            for version in [YarpVersion::V3, YarpVersion::V4] {
                let _ = decode_bottle(&m, version);
            }
        }
    }

    #[test]
    fn huge_counts_and_lengths_fail_fast() {
        // A count of 2^31 (negative as an i32) with 10 bytes left.
        let mut bytes = vec![0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80];
        bytes.extend_from_slice(&[0; 10]);
        assert!(matches!(
            decode_bottle(&bytes, YarpVersion::V4),
            Err(WireError::BadLength { .. })
        ));
        // The largest positive count, and one in a homogeneous int8 list.
        for tag in [256i32, 256 + 32] {
            let mut bytes = tag.to_le_bytes().to_vec();
            bytes.extend_from_slice(&i32::MAX.to_le_bytes());
            bytes.extend_from_slice(&[0; 10]);
            assert!(matches!(
                decode_bottle(&bytes, YarpVersion::V4),
                Err(WireError::Truncated { .. })
            ));
        }
        // A string and a blob claiming 2 GB.
        for tag in [4i32, 12] {
            let mut bytes = Vec::new();
            for x in [256, 1, tag, i32::MAX] {
                bytes.extend_from_slice(&x.to_le_bytes());
            }
            bytes.extend_from_slice(&[0; 10]);
            assert!(matches!(
                decode_bottle(&bytes, YarpVersion::V3),
                Err(WireError::Truncated { .. })
            ));
        }
    }

    fn nested(levels: usize) -> Vec<u8> {
        let mut bytes = Vec::new();
        // Top level, then `levels` lists of one item each, the last empty.
        for _ in 0..levels {
            bytes.extend_from_slice(&[0x00, 0x01, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00]);
        }
        bytes.extend_from_slice(&[0x00, 0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00]);
        bytes
    }

    #[test]
    fn nesting_is_bounded() {
        assert!(decode_bottle(&nested(MAX_DEPTH), YarpVersion::V4).is_ok());
        assert!(matches!(
            decode_bottle(&nested(MAX_DEPTH + 1), YarpVersion::V4),
            Err(WireError::TooDeep { .. })
        ));
        assert!(matches!(
            decode_bottle(&nested(100_000), YarpVersion::V4),
            Err(WireError::TooDeep { .. })
        ));
        // Dicts count as nesting too.
        let mut bytes = vec![0x00, 0x01, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00];
        for _ in 0..10_000 {
            for x in [768, 256, 1, 256, 2, 4, 1] {
                bytes.extend_from_slice(&i32::to_le_bytes(x));
            }
            bytes.push(b'k');
        }
        assert!(matches!(
            decode_bottle(&bytes, YarpVersion::V4),
            Err(WireError::TooDeep { .. })
        ));
    }

    #[test]
    fn bad_tags() {
        let bytes = [0x01, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00];
        assert_eq!(
            decode_bottle(&bytes, YarpVersion::V4),
            Err(WireError::NotAList { tag: 1, at: 0 })
        );
        let mut bytes = Vec::new();
        for x in [256, 1, 7] {
            bytes.extend_from_slice(&i32::to_le_bytes(x));
        }
        assert_eq!(
            decode_bottle(&bytes, YarpVersion::V4),
            Err(WireError::UnknownTag { tag: 7, at: 8 })
        );
        // A homogeneous list of lists does not exist (512 without 256 neither).
        let bytes = [0x00, 0x02, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00];
        assert!(decode_bottle(&bytes, YarpVersion::V4).is_err());
    }
}
