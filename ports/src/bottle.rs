//! YARP-style [`Bottle`] values in YARP's text form, as used on RPC ports.
//!
//! A bottle is a list of [`Value`]s. Its text form (what `yarp rpc` shows and
//! accepts) is a whitespace-separated sequence of values:
//!
//! | value                | text form                         |
//! |----------------------|-----------------------------------|
//! | [`Value::Int`]       | `42`, `-7`, `+3`, `0x1F`          |
//! | [`Value::Float`]     | `1.0`, `-0.5`, `1e3`, `inf`, `nan` |
//! | [`Value::String`]    | `Point`, `/SFM/rpc`, `"hello world"` |
//! | [`Value::Vocab`]     | `[ack]`                           |
//! | [`Value::List`]      | `(1 2 (3 4))`                     |
//! | [`Value::Blob`]      | `{1 2 255}`                       |
//!
//! A bare word that is not a number is a string; strings that would be
//! ambiguous as bare words are written in double quotes with the escapes
//! `\"`, `\\`, `\n`, `\t` and `\r`.
//!
//! Printing ([`fmt::Display`]) and parsing ([`Bottle::parse`]) are inverse:
//! `Bottle::parse(&b.to_string()) == Ok(b)` for every bottle whose lists are
//! nested at most [`MAX_DEPTH`] levels deep (floats that are NaN aside, since
//! NaN never compares equal).
//!
//! ```
//! use iolite_ports::bottle::{Bottle, Value, Vocab};
//!
//! let cmd = Bottle::parse("[ask] ([xd] (0.3 0.1 0.1)) ([pose] [full])").unwrap();
//! assert_eq!(cmd.command().as_deref(), Some("ask"));
//! assert_eq!(cmd.find("pose"), Some(&Value::Vocab(Vocab::new("full").unwrap())));
//!
//! let mut reply = Bottle::new();
//! reply.push(Vocab::ACK);
//! reply.push("12");
//! reply.push(1.0);
//! assert_eq!(reply.to_string(), r#"[ack] "12" 1.0"#);
//! ```

use std::borrow::Cow;
use std::fmt::{self, Write as _};
use std::str::FromStr;

/// The deepest nesting of lists that [`Bottle::parse`] accepts.
///
/// Top-level values are at depth 0, so `(((x)))` has depth 3. Deeper text is
/// rejected with [`ParseBottleErrorKind::TooDeep`].
pub const MAX_DEPTH: usize = 64;

/// Longest blob token kept in a [`ParseBottleErrorKind::InvalidBlobByte`]
/// error, in characters.
const MAX_TOKEN_IN_ERROR: usize = 32;

// ---------------------------------------------------------------------------
// Vocab
// ---------------------------------------------------------------------------

/// A YARP `vocab32`: up to four printable ASCII characters packed into a `u32`,
/// little-endian (the first character is in the lowest byte).
///
/// Allowed characters are ASCII graphic characters (`'!'..='~'`) except `[`
/// and `]`, which delimit a vocab in text (`[ack]`).
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Vocab(u32);

/// Why a string or a code is not a valid [`Vocab`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum VocabError {
    /// The string has no characters.
    #[error("vocab is empty")]
    Empty,
    /// The string has more than four characters (the count is given).
    #[error("vocab has {0} characters, at most 4 are allowed")]
    TooLong(usize),
    /// The string holds a character that a vocab cannot hold.
    #[error("invalid vocab character '{}'", .0.escape_debug())]
    InvalidChar(char),
    /// The `u32` does not encode a valid vocab.
    #[error("invalid vocab code {0:#010x}")]
    InvalidCode(u32),
}

/// Whether `b` may appear in a vocab.
const fn is_vocab_byte(b: u8) -> bool {
    b.is_ascii_graphic() && b != b'[' && b != b']'
}

impl Vocab {
    /// `[ack]`: the usual positive reply.
    pub const ACK: Vocab = Vocab::new_const("ack");
    /// `[nack]`: the usual negative reply.
    pub const NACK: Vocab = Vocab::new_const("nack");
    /// `[ok]`.
    pub const OK: Vocab = Vocab::new_const("ok");
    /// `[fail]`.
    pub const FAIL: Vocab = Vocab::new_const("fail");
    /// `[help]`.
    pub const HELP: Vocab = Vocab::new_const("help");
    /// `[is]`.
    pub const IS: Vocab = Vocab::new_const("is");
    /// `[set]`.
    pub const SET: Vocab = Vocab::new_const("set");
    /// `[get]`.
    pub const GET: Vocab = Vocab::new_const("get");
    /// `[ask]`.
    pub const ASK: Vocab = Vocab::new_const("ask");
    /// `[quit]`.
    pub const QUIT: Vocab = Vocab::new_const("quit");

    /// Encodes 1 to 4 characters as a vocab.
    ///
    /// # Errors
    ///
    /// [`VocabError::Empty`], [`VocabError::TooLong`] or
    /// [`VocabError::InvalidChar`] (a character that is not ASCII graphic, or
    /// is `[` or `]`).
    pub fn new(s: &str) -> Result<Self, VocabError> {
        if s.is_empty() {
            return Err(VocabError::Empty);
        }
        let count = s.chars().count();
        if count > 4 {
            return Err(VocabError::TooLong(count));
        }
        let mut code = 0u32;
        for (i, c) in s.chars().enumerate() {
            if !c.is_ascii() || !is_vocab_byte(c as u8) {
                return Err(VocabError::InvalidChar(c));
            }
            code |= (c as u32) << (8 * i);
        }
        Ok(Vocab(code))
    }

    /// Encodes a vocab at compile time, for constants:
    /// `const XD: Vocab = Vocab::new_const("xd");`.
    ///
    /// # Panics
    ///
    /// If `s` is not a valid vocab (see [`Vocab::new`]); in a `const` this is
    /// a compile error.
    pub const fn new_const(s: &str) -> Self {
        let b = s.as_bytes();
        assert!(
            !b.is_empty() && b.len() <= 4,
            "a vocab has 1 to 4 characters"
        );
        let mut code = 0u32;
        let mut i = 0;
        while i < b.len() {
            assert!(
                is_vocab_byte(b[i]),
                "a vocab holds ASCII graphic characters other than '[' and ']'"
            );
            code |= (b[i] as u32) << (8 * i);
            i += 1;
        }
        Vocab(code)
    }

    /// Decodes a vocab from its `u32` code (as sent in YARP's binary form).
    ///
    /// # Errors
    ///
    /// [`VocabError::InvalidCode`] unless the low bytes are 1 to 4 valid
    /// characters followed only by zero bytes.
    pub fn from_code(code: u32) -> Result<Self, VocabError> {
        let bytes = code.to_le_bytes();
        let len = bytes.iter().position(|&b| b == 0).unwrap_or(4);
        let valid = len > 0
            && bytes[..len].iter().all(|&b| is_vocab_byte(b))
            && bytes[len..].iter().all(|&b| b == 0);
        if valid {
            Ok(Vocab(code))
        } else {
            Err(VocabError::InvalidCode(code))
        }
    }

    /// The packed `u32` code (first character in the lowest byte).
    pub const fn code(self) -> u32 {
        self.0
    }

    /// The characters as bytes, and how many of the four are used.
    fn bytes(self) -> ([u8; 4], usize) {
        let bytes = self.0.to_le_bytes();
        let len = bytes.iter().position(|&b| b == 0).unwrap_or(4);
        (bytes, len)
    }

    /// Whether this vocab spells `s` exactly (case-sensitive).
    pub fn is(self, s: &str) -> bool {
        let (bytes, len) = self.bytes();
        s.as_bytes() == &bytes[..len]
    }
}

impl fmt::Display for Vocab {
    /// The characters, without brackets: `ack`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (bytes, len) = self.bytes();
        for &b in &bytes[..len] {
            f.write_char(char::from(b))?;
        }
        Ok(())
    }
}

impl fmt::Debug for Vocab {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Vocab({:?})", self.to_string())
    }
}

impl FromStr for Vocab {
    type Err = VocabError;

    /// Same as [`Vocab::new`] (no brackets).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Vocab::new(s)
    }
}

impl From<Vocab> for u32 {
    fn from(v: Vocab) -> u32 {
        v.0
    }
}

impl TryFrom<u32> for Vocab {
    type Error = VocabError;

    /// Same as [`Vocab::from_code`].
    fn try_from(code: u32) -> Result<Self, Self::Error> {
        Vocab::from_code(code)
    }
}

// ---------------------------------------------------------------------------
// Value and Bottle
// ---------------------------------------------------------------------------

/// One element of a [`Bottle`].
#[derive(Debug, Clone, PartialEq)]
pub enum Value {
    /// A signed integer: `42`, `-7`, `0x1F`.
    Int(i64),
    /// A double-precision float: `1.0`, `1e3`, `inf`.
    Float(f64),
    /// A string: a bare word such as `Point` or a quoted `"hello world"`.
    String(String),
    /// A vocab: `[ack]`.
    Vocab(Vocab),
    /// A nested list: `(1 2 3)`.
    List(Bottle),
    /// Raw bytes: `{1 2 255}`.
    Blob(Vec<u8>),
}

impl Value {
    /// A list of floats, `(1.0 2.5 ...)`.
    pub fn floats(values: &[f64]) -> Value {
        Value::List(values.iter().map(|x| Value::Float(*x)).collect())
    }

    /// A keyed pair, `(key value)`: the items of YARP's property lists and replies.
    pub fn keyed(key: &str, value: impl Into<Value>) -> Value {
        Value::List(Bottle::new().with(key).with(value))
    }

    /// The integer, if this is an [`Value::Int`].
    pub fn as_int(&self) -> Option<i64> {
        match self {
            Value::Int(i) => Some(*i),
            _ => None,
        }
    }

    /// The number as a float, if this is a [`Value::Float`] or a
    /// [`Value::Int`] (converted, possibly rounded).
    pub fn as_float(&self) -> Option<f64> {
        match self {
            Value::Float(x) => Some(*x),
            Value::Int(i) => Some(*i as f64),
            _ => None,
        }
    }

    /// The text, if this is a [`Value::String`] (a vocab gives `None`; see
    /// [`Value::as_word`]).
    pub fn as_str(&self) -> Option<&str> {
        match self {
            Value::String(s) => Some(s),
            _ => None,
        }
    }

    /// The vocab, if this is a [`Value::Vocab`].
    pub fn as_vocab(&self) -> Option<Vocab> {
        match self {
            Value::Vocab(v) => Some(*v),
            _ => None,
        }
    }

    /// The nested list, if this is a [`Value::List`].
    pub fn as_list(&self) -> Option<&Bottle> {
        match self {
            Value::List(b) => Some(b),
            _ => None,
        }
    }

    /// The nested list, mutably, if this is a [`Value::List`].
    pub fn as_list_mut(&mut self) -> Option<&mut Bottle> {
        match self {
            Value::List(b) => Some(b),
            _ => None,
        }
    }

    /// The bytes, if this is a [`Value::Blob`].
    pub fn as_blob(&self) -> Option<&[u8]> {
        match self {
            Value::Blob(b) => Some(b),
            _ => None,
        }
    }

    /// The text of a [`Value::String`] or of a [`Value::Vocab`] (without
    /// brackets); `None` for other values.
    pub fn as_word(&self) -> Option<Cow<'_, str>> {
        match self {
            Value::String(s) => Some(Cow::Borrowed(s)),
            Value::Vocab(v) => Some(Cow::Owned(v.to_string())),
            _ => None,
        }
    }

    /// Whether this is a [`Value::String`] or a [`Value::Vocab`] that spells
    /// `word` exactly (case-sensitive). Lets RPC servers accept both `help`
    /// and `[help]`.
    pub fn is_word(&self, word: &str) -> bool {
        match self {
            Value::String(s) => s == word,
            Value::Vocab(v) => v.is(word),
            _ => false,
        }
    }
}

impl From<i64> for Value {
    fn from(i: i64) -> Self {
        Value::Int(i)
    }
}

impl From<i32> for Value {
    fn from(i: i32) -> Self {
        Value::Int(i.into())
    }
}

impl From<u32> for Value {
    fn from(i: u32) -> Self {
        Value::Int(i.into())
    }
}

impl From<f64> for Value {
    fn from(x: f64) -> Self {
        Value::Float(x)
    }
}

impl From<f32> for Value {
    fn from(x: f32) -> Self {
        Value::Float(x.into())
    }
}

impl From<&str> for Value {
    fn from(s: &str) -> Self {
        Value::String(s.to_owned())
    }
}

impl From<String> for Value {
    fn from(s: String) -> Self {
        Value::String(s)
    }
}

impl From<Vocab> for Value {
    fn from(v: Vocab) -> Self {
        Value::Vocab(v)
    }
}

impl From<Bottle> for Value {
    fn from(b: Bottle) -> Self {
        Value::List(b)
    }
}

impl From<Vec<u8>> for Value {
    fn from(bytes: Vec<u8>) -> Self {
        Value::Blob(bytes)
    }
}

/// A list of [`Value`]s, YARP's `Bottle`.
///
/// [`fmt::Display`] gives the text form, [`Bottle::parse`] reads it back.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Bottle {
    values: Vec<Value>,
}

impl Bottle {
    /// An empty bottle.
    pub const fn new() -> Self {
        Bottle { values: Vec::new() }
    }

    /// Parses YARP text (see the [module documentation](self)).
    ///
    /// Never panics and never recurses: lists deeper than [`MAX_DEPTH`] are
    /// an error.
    ///
    /// # Errors
    ///
    /// A [`ParseBottleError`] giving the kind of problem and where it is.
    pub fn parse(text: &str) -> Result<Self, ParseBottleError> {
        parse_text(text).map_err(|(kind, offset)| ParseBottleError::new(text, kind, offset))
    }

    /// How many values the bottle holds (a nested list counts as one).
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// Whether the bottle holds no values.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The value at `index`, if any.
    pub fn get(&self, index: usize) -> Option<&Value> {
        self.values.get(index)
    }

    /// The value at `index`, mutably, if any.
    pub fn get_mut(&mut self, index: usize) -> Option<&mut Value> {
        self.values.get_mut(index)
    }

    /// Iterates over the values.
    pub fn iter(&self) -> std::slice::Iter<'_, Value> {
        self.values.iter()
    }

    /// The values as a slice.
    pub fn values(&self) -> &[Value] {
        &self.values
    }

    /// The values, taking the bottle apart.
    pub fn into_values(self) -> Vec<Value> {
        self.values
    }

    /// Appends a value: `b.push(1)`, `b.push("Point")`, `b.push(Vocab::ACK)`.
    pub fn push(&mut self, value: impl Into<Value>) {
        self.values.push(value.into());
    }

    /// Appends a value and returns the bottle, for building in one
    /// expression: `Bottle::new().with(Vocab::ACK).with(3)`.
    #[must_use]
    pub fn with(mut self, value: impl Into<Value>) -> Self {
        self.push(value);
        self
    }

    /// Appends an empty nested list and returns it for filling (YARP's
    /// `addList`).
    pub fn push_list(&mut self) -> &mut Bottle {
        self.values.push(Value::List(Bottle::new()));
        match self.values.last_mut() {
            Some(Value::List(b)) => b,
            _ => unreachable!("a list was just pushed"),
        }
    }

    /// Removes and returns the last value, if any.
    pub fn pop(&mut self) -> Option<Value> {
        self.values.pop()
    }

    /// Removes every value.
    pub fn clear(&mut self) {
        self.values.clear();
    }

    /// The first value as text when it is a string or a vocab: the RPC
    /// command word. `help` and `[help]` both give `"help"`.
    pub fn command(&self) -> Option<Cow<'_, str>> {
        self.values.first().and_then(Value::as_word)
    }

    /// Finds the first nested list whose first element is the word `key`
    /// (a string or a vocab, see [`Value::is_word`]) and returns its second
    /// element: in `(width 320) (height 240)`, `find("height")` is `240`.
    ///
    /// `None` when there is no such list, or it holds only the key. Unlike
    /// YARP, a flat `key value` pair at the top level is not matched.
    pub fn find(&self, key: &str) -> Option<&Value> {
        self.find_group(key).and_then(|group| group.get(1))
    }

    /// Finds the first nested list whose first element is the word `key` and
    /// returns that whole list, key included (YARP's `findGroup`).
    pub fn find_group(&self, key: &str) -> Option<&Bottle> {
        self.values.iter().find_map(|v| match v {
            Value::List(b) if b.get(0).is_some_and(|first| first.is_word(key)) => Some(b),
            _ => None,
        })
    }
}

impl From<Vec<Value>> for Bottle {
    fn from(values: Vec<Value>) -> Self {
        Bottle { values }
    }
}

impl From<Bottle> for Vec<Value> {
    fn from(b: Bottle) -> Self {
        b.values
    }
}

impl<V: Into<Value>> FromIterator<V> for Bottle {
    fn from_iter<I: IntoIterator<Item = V>>(iter: I) -> Self {
        Bottle {
            values: iter.into_iter().map(Into::into).collect(),
        }
    }
}

impl<V: Into<Value>> Extend<V> for Bottle {
    fn extend<I: IntoIterator<Item = V>>(&mut self, iter: I) {
        self.values.extend(iter.into_iter().map(Into::into));
    }
}

impl IntoIterator for Bottle {
    type Item = Value;
    type IntoIter = std::vec::IntoIter<Value>;

    fn into_iter(self) -> Self::IntoIter {
        self.values.into_iter()
    }
}

impl<'a> IntoIterator for &'a Bottle {
    type Item = &'a Value;
    type IntoIter = std::slice::Iter<'a, Value>;

    fn into_iter(self) -> Self::IntoIter {
        self.values.iter()
    }
}

impl FromStr for Bottle {
    type Err = ParseBottleError;

    /// Same as [`Bottle::parse`].
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Bottle::parse(s)
    }
}

// ---------------------------------------------------------------------------
// Printing
// ---------------------------------------------------------------------------

impl fmt::Display for Bottle {
    /// The values in YARP text, separated by single spaces, without
    /// surrounding parentheses.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.values.iter().enumerate() {
            if i > 0 {
                f.write_char(' ')?;
            }
            fmt::Display::fmt(v, f)?;
        }
        Ok(())
    }
}

impl fmt::Display for Value {
    /// The value in YARP text, as it appears inside a bottle.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Int(i) => write!(f, "{i}"),
            Value::Float(x) => write_float(f, *x),
            Value::String(s) => write_string(f, s),
            Value::Vocab(v) => write!(f, "[{v}]"),
            Value::List(b) => write!(f, "({b})"),
            Value::Blob(bytes) => {
                f.write_char('{')?;
                for (i, b) in bytes.iter().enumerate() {
                    if i > 0 {
                        f.write_char(' ')?;
                    }
                    write!(f, "{b}")?;
                }
                f.write_char('}')
            }
        }
    }
}

/// Writes the shortest text that reads back as the same float and cannot be
/// mistaken for an integer.
fn write_float(f: &mut fmt::Formatter<'_>, x: f64) -> fmt::Result {
    // `Debug` is the shortest round-trip form and always has a '.' or an
    // exponent ("1.0", "0.1", "1e300"), or is "inf", "-inf", "NaN".
    let text = format!("{x:?}");
    f.write_str(&text)?;
    if !text.contains(['.', 'e', 'E', 'i', 'N', 'n']) {
        f.write_str(".0")?;
    }
    Ok(())
}

/// Whether a string must be quoted because of this character.
fn needs_quotes_for(c: char) -> bool {
    c.is_whitespace()
        || c.is_control()
        || matches!(c, '"' | '\\' | '(' | ')' | '[' | ']' | '{' | '}')
}

/// Writes a string bare when it reads back as the same string, else quoted.
fn write_string(f: &mut fmt::Formatter<'_>, s: &str) -> fmt::Result {
    let bare = !s.is_empty() && !s.chars().any(needs_quotes_for) && parse_number(s).is_none();
    if bare {
        return f.write_str(s);
    }
    f.write_char('"')?;
    for c in s.chars() {
        match c {
            '"' => f.write_str("\\\"")?,
            '\\' => f.write_str("\\\\")?,
            '\n' => f.write_str("\\n")?,
            '\t' => f.write_str("\\t")?,
            '\r' => f.write_str("\\r")?,
            c => f.write_char(c)?,
        }
    }
    f.write_char('"')
}

// ---------------------------------------------------------------------------
// Parsing
// ---------------------------------------------------------------------------

/// What is wrong with text given to [`Bottle::parse`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ParseBottleErrorKind {
    /// A `(` is never closed (the error points at it).
    #[error("unbalanced '('")]
    UnbalancedOpen,
    /// A `)` closes nothing.
    #[error("unbalanced ')'")]
    UnbalancedClose,
    /// A `"` string is never closed (the error points at its opening quote).
    #[error("unterminated string")]
    UnterminatedString,
    /// A backslash in a string is followed by something other than `"`,
    /// `\`, `n`, `t` or `r` (the character is given).
    #[error("bad escape '\\{}' in string", .0.escape_debug())]
    BadEscape(char),
    /// A `[` vocab has no `]` before whitespace or the end of the text.
    #[error("unterminated vocab")]
    UnterminatedVocab,
    /// The text between `[` and `]` is not a valid vocab.
    #[error("invalid vocab: {0}")]
    InvalidVocab(VocabError),
    /// A `{` blob is never closed.
    #[error("unterminated blob")]
    UnterminatedBlob,
    /// A blob element is not a decimal number from 0 to 255 (the element is
    /// given, shortened if long).
    #[error("invalid blob byte '{}'", .0.escape_debug())]
    InvalidBlobByte(String),
    /// A string, vocab or blob is directly followed by something other than
    /// whitespace, a parenthesis or the end (the closing character is given).
    #[error("expected whitespace or a parenthesis after '{0}'")]
    MissingSeparator(char),
    /// Lists are nested deeper than [`MAX_DEPTH`].
    #[error("lists nested deeper than {MAX_DEPTH} levels")]
    TooDeep,
}

/// An error from [`Bottle::parse`]: what is wrong and where.
///
/// Displays as `column 12: unbalanced ')'`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("column {column}: {kind}")]
pub struct ParseBottleError {
    /// What is wrong.
    pub kind: ParseBottleErrorKind,
    /// Byte offset into the text of where it is wrong.
    pub offset: usize,
    /// 1-based character (not byte) position of `offset` in the text.
    pub column: usize,
}

impl ParseBottleError {
    fn new(text: &str, kind: ParseBottleErrorKind, offset: usize) -> Self {
        let column = text.get(..offset).map_or(offset, |s| s.chars().count()) + 1;
        ParseBottleError {
            kind,
            offset,
            column,
        }
    }
}

/// An error kind and the byte offset where it happens.
type RawError = (ParseBottleErrorKind, usize);

/// Whether `c` ends a bare word.
fn is_delimiter(c: char) -> bool {
    c.is_whitespace() || c == '(' || c == ')'
}

/// The byte offset where the bare token starting at `start` ends.
fn token_end(text: &str, start: usize, ends: impl Fn(char) -> bool) -> usize {
    text[start..].find(ends).map_or(text.len(), |i| start + i)
}

/// The parser: iterative, with an explicit stack of open lists.
fn parse_text(text: &str) -> Result<Bottle, RawError> {
    // Open lists: the values of the enclosing list, and the offset of '('.
    let mut stack: Vec<(Vec<Value>, usize)> = Vec::new();
    let mut current: Vec<Value> = Vec::new();
    let mut pos = 0;
    while let Some(c) = text[pos..].chars().next() {
        let start = pos;
        match c {
            c if c.is_whitespace() => pos += c.len_utf8(),
            '(' => {
                if stack.len() >= MAX_DEPTH {
                    return Err((ParseBottleErrorKind::TooDeep, start));
                }
                stack.push((std::mem::take(&mut current), start));
                pos += 1;
            }
            ')' => {
                let Some((parent, _)) = stack.pop() else {
                    return Err((ParseBottleErrorKind::UnbalancedClose, start));
                };
                let inner = std::mem::replace(&mut current, parent);
                current.push(Value::List(Bottle { values: inner }));
                pos += 1;
            }
            '"' => {
                let (s, end) = parse_quoted(text, start)?;
                current.push(Value::String(s));
                pos = expect_separator(text, end, '"')?;
            }
            '[' => {
                let (v, end) = parse_vocab(text, start)?;
                current.push(Value::Vocab(v));
                pos = expect_separator(text, end, ']')?;
            }
            '{' => {
                let (bytes, end) = parse_blob(text, start)?;
                current.push(Value::Blob(bytes));
                pos = expect_separator(text, end, '}')?;
            }
            _ => {
                let end = token_end(text, start, is_delimiter);
                let word = &text[start..end];
                current.push(parse_number(word).unwrap_or_else(|| Value::String(word.to_owned())));
                pos = end;
            }
        }
    }
    if let Some(&(_, open)) = stack.last() {
        return Err((ParseBottleErrorKind::UnbalancedOpen, open));
    }
    Ok(Bottle { values: current })
}

/// Checks that a string, vocab or blob ending at `end` is followed by a
/// delimiter or the end of the text; returns `end`.
fn expect_separator(text: &str, end: usize, closer: char) -> Result<usize, RawError> {
    match text[end..].chars().next() {
        Some(c) if !is_delimiter(c) => Err((ParseBottleErrorKind::MissingSeparator(closer), end)),
        _ => Ok(end),
    }
}

/// Parses the quoted string whose `"` is at `start`; returns it and the
/// offset just past the closing quote.
fn parse_quoted(text: &str, start: usize) -> Result<(String, usize), RawError> {
    let mut out = String::new();
    let mut chars = text[start + 1..].char_indices();
    while let Some((i, c)) = chars.next() {
        match c {
            '"' => return Ok((out, start + 1 + i + 1)),
            '\\' => match chars.next() {
                Some((_, '"')) => out.push('"'),
                Some((_, '\\')) => out.push('\\'),
                Some((_, 'n')) => out.push('\n'),
                Some((_, 't')) => out.push('\t'),
                Some((_, 'r')) => out.push('\r'),
                Some((_, other)) => {
                    return Err((ParseBottleErrorKind::BadEscape(other), start + 1 + i));
                }
                None => break,
            },
            c => out.push(c),
        }
    }
    Err((ParseBottleErrorKind::UnterminatedString, start))
}

/// Parses the vocab whose `[` is at `start`; returns it and the offset just
/// past the `]`.
fn parse_vocab(text: &str, start: usize) -> Result<(Vocab, usize), RawError> {
    let body_start = start + 1;
    let body_end = token_end(text, body_start, |c| c == ']' || c.is_whitespace());
    if !text[body_end..].starts_with(']') {
        return Err((ParseBottleErrorKind::UnterminatedVocab, start));
    }
    let vocab = Vocab::new(&text[body_start..body_end])
        .map_err(|e| (ParseBottleErrorKind::InvalidVocab(e), start))?;
    Ok((vocab, body_end + 1))
}

/// Parses the blob whose `{` is at `start`; returns its bytes and the offset
/// just past the `}`.
fn parse_blob(text: &str, start: usize) -> Result<(Vec<u8>, usize), RawError> {
    let mut bytes = Vec::new();
    let mut pos = start + 1;
    loop {
        match text[pos..].chars().next() {
            None => return Err((ParseBottleErrorKind::UnterminatedBlob, start)),
            Some('}') => return Ok((bytes, pos + 1)),
            Some(c) if c.is_whitespace() => pos += c.len_utf8(),
            Some(_) => {
                let end = token_end(text, pos, |c| c == '}' || c.is_whitespace());
                let token = &text[pos..end];
                let byte = token
                    .bytes()
                    .all(|b| b.is_ascii_digit())
                    .then(|| token.parse::<u8>().ok())
                    .flatten();
                match byte {
                    Some(b) => bytes.push(b),
                    None => {
                        let shown: String = token.chars().take(MAX_TOKEN_IN_ERROR).collect();
                        return Err((ParseBottleErrorKind::InvalidBlobByte(shown), pos));
                    }
                }
                pos = end;
            }
        }
    }
}

/// Reads a bare word as a number: `Some(Int)` or `Some(Float)`, or `None`
/// when it is a plain word (a string).
///
/// - optional sign and decimal digits: an `Int`, or a `Float` when too large
///   for `i64`;
/// - optional sign and `0x`/`0X` with hex digits: an `Int` when it fits
///   `i64`, else a word;
/// - a word with `.`, `e` or `E` that Rust's `f64` parser accepts, or `inf`,
///   `infinity`, `nan` with an optional sign (any case): a `Float`.
fn parse_number(word: &str) -> Option<Value> {
    let negative = word.starts_with('-');
    let unsigned = word.strip_prefix(['+', '-']).unwrap_or(word);
    if unsigned.is_empty() {
        return None;
    }
    if unsigned.bytes().all(|b| b.is_ascii_digit()) {
        return match word.parse::<i64>() {
            Ok(i) => Some(Value::Int(i)),
            Err(_) => word.parse::<f64>().ok().map(Value::Float),
        };
    }
    if let Some(hex) = unsigned
        .strip_prefix("0x")
        .or_else(|| unsigned.strip_prefix("0X"))
    {
        if hex.is_empty() || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            return None;
        }
        let magnitude = i128::from(u64::from_str_radix(hex, 16).ok()?);
        let signed = if negative { -magnitude } else { magnitude };
        return i64::try_from(signed).ok().map(Value::Int);
    }
    let special = ["inf", "infinity", "nan"]
        .iter()
        .any(|w| unsigned.eq_ignore_ascii_case(w));
    if special || unsigned.contains(['.', 'e', 'E']) {
        return word.parse::<f64>().ok().map(Value::Float);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(text: &str) -> Value {
        Value::String(text.to_owned())
    }

    fn v(text: &str) -> Value {
        Value::Vocab(Vocab::new(text).unwrap())
    }

    fn list(values: Vec<Value>) -> Value {
        Value::List(Bottle::from(values))
    }

    fn parse(text: &str) -> Bottle {
        Bottle::parse(text).unwrap_or_else(|e| panic!("{text:?}: {e}"))
    }

    fn parse_err(text: &str) -> ParseBottleError {
        match Bottle::parse(text) {
            Ok(b) => panic!("{text:?} parsed as {b:?}"),
            Err(e) => e,
        }
    }

    /// Equality that treats NaN as equal to NaN.
    fn same_value(a: &Value, b: &Value) -> bool {
        match (a, b) {
            (Value::Float(x), Value::Float(y)) => x == y || (x.is_nan() && y.is_nan()),
            (Value::List(x), Value::List(y)) => same(x, y),
            _ => a == b,
        }
    }

    fn same(a: &Bottle, b: &Bottle) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(x, y)| same_value(x, y))
    }

    fn assert_round_trip(b: &Bottle) {
        let text = b.to_string();
        match Bottle::parse(&text) {
            Ok(back) => assert!(same(b, &back), "{b:?} -> {text:?} -> {back:?}"),
            Err(e) => panic!("{b:?} -> {text:?} does not parse: {e}"),
        }
    }

    #[test]
    fn sfm_point_command() {
        let b = parse("Point 160 120");
        assert_eq!(
            b,
            Bottle::from(vec![s("Point"), Value::Int(160), Value::Int(120)])
        );
        assert_eq!(b.command().as_deref(), Some("Point"));
        assert_eq!(b.get(1).and_then(Value::as_int), Some(160));
        assert_eq!(b.get(2).and_then(Value::as_float), Some(120.0));
        assert_eq!(b.to_string(), "Point 160 120");
        let b = parse("  Point\t160\n 120  ");
        assert_eq!(b.to_string(), "Point 160 120");
    }

    #[test]
    #[allow(clippy::approx_constant)] // 3.14 is what the iKin client sends
    fn ikin_ask_command() {
        let text = "[ask] ([xd] (0.3 0.1 0.1 0.0 0.0 1.0 3.14)) ([pose] [full])";
        let b = parse(text);
        let xd = vec![0.3, 0.1, 0.1, 0.0, 0.0, 1.0, 3.14];
        assert_eq!(
            b,
            Bottle::from(vec![
                v("ask"),
                list(vec![
                    v("xd"),
                    list(xd.iter().map(|&x| Value::Float(x)).collect())
                ]),
                list(vec![v("pose"), v("full")]),
            ])
        );
        assert_eq!(b.command().as_deref(), Some("ask"));
        assert!(b.get(0).unwrap().is_word("ask"));
        assert_eq!(b.get(0).unwrap().as_vocab(), Some(Vocab::ASK));
        let got: Vec<f64> = b
            .find("xd")
            .and_then(Value::as_list)
            .unwrap()
            .iter()
            .map(|x| x.as_float().unwrap())
            .collect();
        assert_eq!(got, xd);
        assert!(b.find("pose").unwrap().is_word("full"));
        assert_eq!(b.find_group("pose").unwrap().len(), 2);
        assert_eq!(b.find("ask"), None);
        assert_eq!(b.to_string(), text);
    }

    #[test]
    fn words_and_strings() {
        let b = parse(r#"ack /SFM/rpc left:o "hello world" 'x' a"b é"#);
        assert_eq!(
            b,
            Bottle::from(vec![
                s("ack"),
                s("/SFM/rpc"),
                s("left:o"),
                s("hello world"),
                s("'x'"),
                s("a\"b"),
                s("é"),
            ])
        );
        assert!(b.get(0).unwrap().is_word("ack"));
        assert!(!b.get(0).unwrap().is_word("Ack"));
        assert_eq!(b.get(0).unwrap().as_vocab(), None);
        assert_eq!(b.get(1).unwrap().as_str(), Some("/SFM/rpc"));
        assert_eq!(
            b.to_string(),
            r#"ack /SFM/rpc left:o "hello world" 'x' "a\"b" é"#
        );
    }

    #[test]
    fn nested_lists() {
        let b = parse("(a (b (c)) ()) d()(e)");
        assert_eq!(
            b,
            Bottle::from(vec![
                list(vec![
                    s("a"),
                    list(vec![s("b"), list(vec![s("c")])]),
                    list(vec![]),
                ]),
                s("d"),
                list(vec![]),
                list(vec![s("e")]),
            ])
        );
        assert_eq!(b.to_string(), "(a (b (c)) ()) d () (e)");
        assert_eq!(parse("").len(), 0);
        assert!(parse(" \t\n").is_empty());
        assert_eq!(parse("()").to_string(), "()");
    }

    #[test]
    fn escapes() {
        let b = parse(
            r#""a\"b" "back\\slash" "line\nbreak" "tab\tx" "cr\rx" "" "raw
newline" "(x)""#,
        );
        assert_eq!(
            b,
            Bottle::from(vec![
                s("a\"b"),
                s("back\\slash"),
                s("line\nbreak"),
                s("tab\tx"),
                s("cr\rx"),
                s(""),
                s("raw\nnewline"),
                s("(x)"),
            ])
        );
        assert_eq!(
            b.to_string(),
            r#""a\"b" "back\\slash" "line\nbreak" "tab\tx" "cr\rx" "" "raw\nnewline" "(x)""#
        );
    }

    #[test]
    fn ints_and_floats() {
        let b = parse("1 1.0 1e3 -0.5 +7 -0 0x1F -0x10 0XfF 1E-2 .5 5. inf -inf NaN Infinity");
        let expected = vec![
            Value::Int(1),
            Value::Float(1.0),
            Value::Float(1000.0),
            Value::Float(-0.5),
            Value::Int(7),
            Value::Int(0),
            Value::Int(31),
            Value::Int(-16),
            Value::Int(255),
            Value::Float(0.01),
            Value::Float(0.5),
            Value::Float(5.0),
            Value::Float(f64::INFINITY),
            Value::Float(f64::NEG_INFINITY),
        ];
        assert_eq!(&b.values()[..expected.len()], &expected[..]);
        assert!(b.get(14).unwrap().as_float().unwrap().is_nan());
        assert_eq!(b.get(15), Some(&Value::Float(f64::INFINITY)));

        // Limits of i64: out of range decimal becomes a float.
        let b = parse("9223372036854775807 -9223372036854775808 9223372036854775808");
        assert_eq!(b.get(0), Some(&Value::Int(i64::MAX)));
        assert_eq!(b.get(1), Some(&Value::Int(i64::MIN)));
        assert_eq!(b.get(2), Some(&Value::Float(9223372036854775808.0)));
        assert_eq!(
            parse("0x7fffffffffffffff").get(0),
            Some(&Value::Int(i64::MAX))
        );
        assert_eq!(
            parse("-0x8000000000000000").get(0),
            Some(&Value::Int(i64::MIN))
        );
        assert_eq!(
            parse("0x8000000000000000").get(0),
            Some(&s("0x8000000000000000"))
        );

        // Not numbers.
        for word in [
            "1.2.3", "0x", "0xg", "-", "+", "1e", "e5", ".", "1a", "--1", "nan1", "x1.5",
        ] {
            assert_eq!(parse(word), Bottle::from(vec![s(word)]), "{word}");
        }
    }

    #[test]
    fn float_printing() {
        let cases = [
            (1.0, "1.0"),
            (0.1, "0.1"),
            (-0.5, "-0.5"),
            (1e300, "1e300"),
            (1e-7, "1e-7"),
            (1e16, "1e16"),
            (123456.0, "123456.0"),
            (-0.0, "-0.0"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
            (f64::NAN, "NaN"),
        ];
        for (x, text) in cases {
            assert_eq!(Value::Float(x).to_string(), text);
            assert_round_trip(&Bottle::from(vec![Value::Float(x)]));
        }
        assert_eq!(
            Value::Float(f64::MAX).to_string().parse::<f64>(),
            Ok(f64::MAX)
        );
    }

    #[test]
    fn string_quoting() {
        let cases = [
            ("Point", "Point"),
            ("/SFM/rpc", "/SFM/rpc"),
            ("12", "\"12\""),
            ("-3", "\"-3\""),
            ("1.5", "\"1.5\""),
            ("1e3", "\"1e3\""),
            ("0x10", "\"0x10\""),
            ("inf", "\"inf\""),
            ("NaN", "\"NaN\""),
            ("1.2.3", "1.2.3"),
            ("", "\"\""),
            ("a b", "\"a b\""),
            ("[ack]", "\"[ack]\""),
            ("{1}", "\"{1}\""),
            ("x]", "\"x]\""),
            ("(", "\"(\""),
            ("a\\b", "\"a\\\\b\""),
            ("\u{7}", "\"\u{7}\""),
            ("a\u{a0}b", "\"a\u{a0}b\""),
        ];
        for (text, printed) in cases {
            let b = Bottle::from(vec![s(text)]);
            assert_eq!(b.to_string(), printed, "{text:?}");
            assert_round_trip(&b);
        }
    }

    #[test]
    fn vocabs() {
        let ack = Vocab::new("ack").unwrap();
        assert_eq!(ack, Vocab::ACK);
        assert_eq!(
            ack.code(),
            u32::from(b'a') | u32::from(b'c') << 8 | u32::from(b'k') << 16
        );
        assert_eq!(ack.to_string(), "ack");
        assert_eq!(format!("{ack:?}"), "Vocab(\"ack\")");
        assert_eq!(Vocab::from_code(ack.code()), Ok(ack));
        assert_eq!(
            Vocab::new("nack").unwrap().code(),
            u32::from_le_bytes(*b"nack")
        );
        assert!(ack.is("ack") && !ack.is("ac") && !ack.is("ackk"));
        assert_eq!(Vocab::new(""), Err(VocabError::Empty));
        assert_eq!(Vocab::new("abcde"), Err(VocabError::TooLong(5)));
        assert_eq!(Vocab::new("a b"), Err(VocabError::InvalidChar(' ')));
        assert_eq!(Vocab::new("é"), Err(VocabError::InvalidChar('é')));
        assert_eq!(Vocab::new("a]"), Err(VocabError::InvalidChar(']')));
        assert_eq!(Vocab::from_code(0), Err(VocabError::InvalidCode(0)));
        assert_eq!(
            Vocab::from_code(0x6100_0061),
            Err(VocabError::InvalidCode(0x6100_0061))
        );
        assert_eq!("xd".parse::<Vocab>(), Ok(Vocab::new_const("xd")));

        let b = parse("[ack] [nack] [a(b] [!~]");
        assert_eq!(
            b,
            Bottle::from(vec![v("ack"), v("nack"), v("a(b"), v("!~")])
        );
        assert_eq!(b.to_string(), "[ack] [nack] [a(b] [!~]");
        assert!(b.get(0).unwrap().is_word("ack"));
        assert_eq!(b.get(0).unwrap().as_str(), None);
        assert_eq!(b.get(0).unwrap().as_word().as_deref(), Some("ack"));
        assert_eq!(parse("[help]").command().as_deref(), Some("help"));
    }

    #[test]
    fn blobs() {
        let b = parse("{1 2 255} {} { 0 } {007}");
        assert_eq!(
            b,
            Bottle::from(vec![
                Value::Blob(vec![1, 2, 255]),
                Value::Blob(vec![]),
                Value::Blob(vec![0]),
                Value::Blob(vec![7]),
            ])
        );
        assert_eq!(b.to_string(), "{1 2 255} {} {0} {7}");
        assert_eq!(b.get(0).unwrap().as_blob(), Some(&[1u8, 2, 255][..]));
    }

    #[test]
    fn find_and_groups() {
        let b = parse("(width 320) ([hgt] 240) (name \"left cam\") (empty) width 5 (width 1)");
        assert_eq!(b.find("width"), Some(&Value::Int(320)));
        assert_eq!(b.find("hgt"), Some(&Value::Int(240)));
        assert_eq!(b.find("name").and_then(Value::as_str), Some("left cam"));
        assert_eq!(b.find("empty"), None);
        assert_eq!(b.find_group("empty"), Some(&Bottle::from(vec![s("empty")])));
        assert_eq!(b.find("missing"), None);
        assert_eq!(b.find("320"), None);
        assert_eq!(
            b.find_group("hgt"),
            Some(&Bottle::from(vec![v("hgt"), Value::Int(240)]))
        );
        // Numbers are never keys.
        assert_eq!(parse("(1 2)").find("1"), None);
    }

    #[test]
    fn building() {
        let mut b = Bottle::new();
        assert!(b.is_empty());
        b.push(Vocab::ACK);
        b.push(3);
        b.push(4i64);
        b.push(2.5);
        b.push("12");
        b.push(String::from("x y"));
        b.push(vec![1u8, 2]);
        b.push(Bottle::new().with("a").with(1));
        let inner = b.push_list();
        inner.push("pose");
        inner.push(Vocab::new_const("full"));
        assert_eq!(b.len(), 9);
        assert_eq!(
            b.to_string(),
            r#"[ack] 3 4 2.5 "12" "x y" {1 2} (a 1) (pose [full])"#
        );
        assert!(b.find("pose").unwrap().is_word("full"));
        assert_eq!(b.iter().filter_map(Value::as_int).sum::<i64>(), 7);
        let collected: Bottle = ["a", "b"].into_iter().collect();
        assert_eq!(collected.to_string(), "a b");
        let mut ext = collected.clone();
        ext.extend([1, 2]);
        assert_eq!(ext.to_string(), "a b 1 2");
        assert_eq!(ext.pop(), Some(Value::Int(2)));
        assert_eq!((&ext).into_iter().count(), 3);
        assert_eq!(ext.clone().into_values().len(), 3);
        ext.clear();
        assert!(ext.is_empty());
        assert_eq!(Value::Int(2).as_float(), Some(2.0));
        assert_eq!(Value::Float(2.0).as_int(), None);
        assert_eq!("Point 1 2".parse::<Bottle>(), Ok(parse("Point 1 2")));
        assert_eq!(Bottle::new().command(), None);
        assert_eq!(parse("5 x").command(), None);
    }

    #[test]
    fn round_trip_hand_made() {
        let bottles = vec![
            Bottle::new(),
            Bottle::from(vec![s("12")]),
            Bottle::from(vec![
                s("-12"),
                s("+1"),
                s("1e5"),
                s(".5"),
                s("infinity"),
                s("-NaN"),
            ]),
            Bottle::from(vec![
                s(""),
                s(" "),
                s("\""),
                s("\\"),
                s("\\\""),
                s("\n\r\t"),
            ]),
            Bottle::from(vec![
                s("["),
                s("]"),
                s("{"),
                s("}"),
                s("("),
                s(")"),
                s("[ab]"),
            ]),
            Bottle::from(vec![s("héllo wörld"), s("日本"), s("\u{0}"), s("\u{2028}")]),
            Bottle::from(vec![
                Value::Int(i64::MIN),
                Value::Int(i64::MAX),
                Value::Int(0),
            ]),
            Bottle::from(vec![
                Value::Float(f64::MIN_POSITIVE),
                Value::Float(5e-324),
                Value::Float(f64::MAX),
                Value::Float(-1e-300),
                Value::Float(9007199254740993.0),
            ]),
            Bottle::from(vec![v("!"), v("~~~~"), v("a\"b"), v("(){}")]),
            Bottle::from(vec![Value::Blob((0..=255).collect()), Value::Blob(vec![])]),
            Bottle::from(vec![list(vec![]), list(vec![list(vec![list(vec![])])])]),
            parse("[ask] ([xd] (0.3 0.1 0.1 0.0 0.0 1.0 3.14)) ([pose] [full])"),
            Bottle::from(vec![
                list(vec![s("a b"), Value::Float(1.0), v("x")]),
                s("12"),
            ]),
        ];
        for b in &bottles {
            assert_round_trip(b);
        }
        // Deepest allowed nesting.
        let mut deep = Bottle::from(vec![s("core")]);
        for _ in 0..MAX_DEPTH {
            deep = Bottle::from(vec![Value::List(deep)]);
        }
        // `deep` itself is the top level, so its lists nest MAX_DEPTH deep.
        assert_round_trip(&deep);
    }

    #[test]
    fn error_kinds_and_columns() {
        use ParseBottleErrorKind as K;
        let cases: Vec<(&str, ParseBottleErrorKind, usize)> = vec![
            ("Point 1 2 3)", K::UnbalancedClose, 12),
            (")", K::UnbalancedClose, 1),
            ("(a) b)", K::UnbalancedClose, 6),
            ("(a", K::UnbalancedOpen, 1),
            ("(a (b", K::UnbalancedOpen, 4),
            ("((a) (b)", K::UnbalancedOpen, 1),
            ("x \"abc", K::UnterminatedString, 3),
            ("\"abc\\", K::UnterminatedString, 1),
            ("\"a\\qb\"", K::BadEscape('q'), 3),
            ("\"a\\'\"", K::BadEscape('\''), 3),
            ("[abc", K::UnterminatedVocab, 1),
            ("a [ab cd]", K::UnterminatedVocab, 3),
            ("[abcde]", K::InvalidVocab(VocabError::TooLong(5)), 1),
            ("x []", K::InvalidVocab(VocabError::Empty), 3),
            ("[a[]", K::InvalidVocab(VocabError::InvalidChar('[')), 1),
            ("[aé]", K::InvalidVocab(VocabError::InvalidChar('é')), 1),
            ("{1 2", K::UnterminatedBlob, 1),
            ("a {1 2 256}", K::InvalidBlobByte("256".into()), 8),
            ("{-1}", K::InvalidBlobByte("-1".into()), 2),
            ("{1 (2)}", K::InvalidBlobByte("(2)".into()), 4),
            ("{+1}", K::InvalidBlobByte("+1".into()), 2),
            ("[ab]c", K::MissingSeparator(']'), 5),
            ("\"a\"b", K::MissingSeparator('"'), 4),
            ("{1}{2}", K::MissingSeparator('}'), 4),
            // Columns count characters, offsets count bytes.
            ("é )", K::UnbalancedClose, 3),
        ];
        for (text, kind, column) in cases {
            let e = parse_err(text);
            assert_eq!((&e.kind, e.column), (&kind, column), "{text:?}: {e}");
            assert_eq!(text[..e.offset].chars().count() + 1, column, "{text:?}");
        }
        assert_eq!(parse_err("é )").offset, 3);
        assert_eq!(
            parse_err("Point 1 2 3)").to_string(),
            "column 12: unbalanced ')'"
        );
        assert_eq!(parse_err("(a").to_string(), "column 1: unbalanced '('");
        assert_eq!(
            parse_err("\"x").to_string(),
            "column 1: unterminated string"
        );
        assert_eq!(
            parse_err("\"\\q\"").to_string(),
            "column 2: bad escape '\\q' in string"
        );
        assert_eq!(
            parse_err("[abcde]").to_string(),
            "column 1: invalid vocab: vocab has 5 characters, at most 4 are allowed"
        );
        assert_eq!(
            parse_err("{300}").to_string(),
            "column 2: invalid blob byte '300'"
        );
        let long = format!("{{{}}}", "9".repeat(1000));
        match parse_err(&long).kind {
            K::InvalidBlobByte(t) => assert_eq!(t.len(), MAX_TOKEN_IN_ERROR),
            k => panic!("{k:?}"),
        }
    }

    #[test]
    fn depth_limit() {
        let nested = |depth: usize| format!("{}x{}", "(".repeat(depth), ")".repeat(depth));
        let b = parse(&nested(MAX_DEPTH));
        let mut cur = &b;
        for _ in 0..MAX_DEPTH {
            cur = cur.get(0).and_then(Value::as_list).unwrap();
        }
        assert_eq!(cur, &Bottle::from(vec![s("x")]));

        let e = parse_err(&nested(MAX_DEPTH + 1));
        assert_eq!(e.kind, ParseBottleErrorKind::TooDeep);
        assert_eq!(e.column, MAX_DEPTH + 1);
        assert_eq!(
            e.to_string(),
            "column 65: lists nested deeper than 64 levels"
        );

        // Far deeper input is an error, not a stack overflow.
        let e = parse_err(&"(".repeat(1_000_000));
        assert_eq!(e.kind, ParseBottleErrorKind::TooDeep);
        let e = parse_err(&")".repeat(1_000_000));
        assert_eq!(
            (e.kind, e.column),
            (ParseBottleErrorKind::UnbalancedClose, 1)
        );
        // Many sibling lists are fine.
        assert_eq!(parse(&"() ".repeat(100_000)).len(), 100_000);
    }

    /// A small deterministic generator (64-bit LCG, high bits used).
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> u32 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (self.0 >> 33) as u32
        }

        fn below(&mut self, n: usize) -> usize {
            self.next() as usize % n
        }
    }

    #[test]
    fn fuzz_text() {
        const ALPHABET: &[u8] =
            b"()()[][]{}{}\"\"\\\\    \t\n0123456789012345..--+eExXfainAFk/:;,'~";
        let mut rng = Lcg(0x1c0b_5eed);
        let mut parsed = 0;
        for _ in 0..20_000 {
            let len = rng.below(40);
            let text: String = (0..len)
                .map(|_| char::from(ALPHABET[rng.below(ALPHABET.len())]))
                .collect();
            let Ok(b) = Bottle::parse(&text) else {
                continue;
            };
            parsed += 1;
            assert_round_trip(&b);
            // Printing is canonical: printing the re-parsed bottle again is stable.
            let printed = b.to_string();
            assert_eq!(Bottle::parse(&printed).unwrap().to_string(), printed);
        }
        assert!(parsed > 1000, "only {parsed} inputs parsed");
    }

    /// A random bottle, with tricky strings, any float bits and some nesting.
    fn random_bottle(rng: &mut Lcg, depth: usize) -> Bottle {
        const PIECES: &[&str] = &[
            "", " ", "a", "12", "-1", "1.5", "1e3", "inf", "nan", "0x1f", "\"", "\\", "(", ")",
            "[", "]", "{", "}", "\n", "\t", "\r", "é", "\u{0}", "\u{a0}", "Point", "/SFM/rpc",
            "[ack]", "x", "e",
        ];
        let len = rng.below(6);
        (0..len)
            .map(|_| match rng.below(if depth < 6 { 7 } else { 6 }) {
                0 => Value::Int(
                    (u64::from(rng.next()) << 32 | u64::from(rng.next())) as i64 >> rng.below(64),
                ),
                1 => Value::Float(f64::from_bits(
                    u64::from(rng.next()) << 32 | u64::from(rng.next()),
                )),
                2 => {
                    let n = rng.below(4);
                    Value::String((0..n).map(|_| PIECES[rng.below(PIECES.len())]).collect())
                }
                3 => {
                    let n = 1 + rng.below(4);
                    let text: String = (0..n)
                        .map(|_| char::from(b'!' + rng.below(94) as u8))
                        .filter(|c| *c != '[' && *c != ']')
                        .collect();
                    Vocab::new(&text).map_or(Value::Int(0), Value::Vocab)
                }
                4 => Value::Blob((0..rng.below(5)).map(|_| rng.next() as u8).collect()),
                5 => Value::Float(rng.below(2000) as f64 / 8.0 - 100.0),
                _ => Value::List(random_bottle(rng, depth + 1)),
            })
            .collect()
    }

    #[test]
    fn fuzz_round_trip_bottles() {
        let mut rng = Lcg(42);
        for _ in 0..20_000 {
            let b = random_bottle(&mut rng, 0);
            assert_round_trip(&b);
        }
    }
}
