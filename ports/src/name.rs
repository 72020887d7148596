//! Validated YARP port names (`/sfm/disp:o`) and module prefixes (`/sfm`).

use std::fmt;

use thiserror::Error;

/// The longest port name accepted; iceoryx2 service names are limited to 255 bytes and
/// iolite keeps room for the suffixes it adds to internal services.
pub const MAX_PORT_NAME_LEN: usize = 200;

/// Why a text is not a valid port name or module prefix.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[non_exhaustive]
pub enum PortNameErrorKind {
    /// The name is empty.
    #[error("the name is empty")]
    Empty,
    /// The name does not start with `/`.
    #[error("a port name must start with '/'")]
    MissingLeadingSlash,
    /// The name is longer than [`MAX_PORT_NAME_LEN`] bytes.
    #[error("the name is longer than {MAX_PORT_NAME_LEN} bytes")]
    TooLong,
    /// The name holds a character outside the allowed set.
    #[error("character {0:?} is not allowed (use letters, digits and / _ - . : + @)")]
    BadCharacter(char),
    /// Two slashes in a row, or a name that ends with `/`.
    #[error("empty path segment (a '//' or a trailing '/')")]
    EmptySegment,
}

/// A text that was rejected as a port name, with the reason.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("invalid port name {name:?}: {kind}")]
pub struct PortNameError {
    /// The rejected text.
    pub name: String,
    /// Why it was rejected.
    pub kind: PortNameErrorKind,
}

/// A YARP-style port name such as `/sfm/disp:o`, `/icub/camcalib/left/out` or `/SFM/rpc`.
///
/// Rules: starts with `/`, at most [`MAX_PORT_NAME_LEN`] bytes, ASCII letters, digits and
/// `/ _ - . : + @` only, no empty path segment.
///
/// # Example
/// ```
/// use iolite_ports::PortName;
/// let name = PortName::new("/sfm/disp:o")?;
/// assert_eq!(name.as_str(), "/sfm/disp:o");
/// assert!(PortName::new("sfm/disp:o").is_err());
/// # Ok::<(), iolite_ports::PortNameError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PortName(String);

impl PortName {
    /// Validates `name` as a port name.
    ///
    /// # Errors
    /// [`PortNameError`] naming the first rule the text breaks.
    pub fn new(name: &str) -> Result<Self, PortNameError> {
        validate(name).map_err(|kind| PortNameError {
            name: name.to_owned(),
            kind,
        })?;
        Ok(Self(name.to_owned()))
    }

    /// The name as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The name of an internal companion service, such as the wake-up events of an RPC port.
    pub(crate) fn companion(&self, tag: &str) -> String {
        format!("{}#{tag}", self.0)
    }
}

impl fmt::Display for PortName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::str::FromStr for PortName {
    type Err = PortNameError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::new(s)
    }
}

impl AsRef<str> for PortName {
    fn as_ref(&self) -> &str {
        &self.0
    }
}

/// A module's name, the prefix of all its ports (`/SFM`, `/lbpExtract`), set with `--name`.
///
/// It follows the rules of [`PortName`]; [`ModuleName::port`] appends a suffix to build the
/// name of one of the module's ports.
///
/// # Example
/// ```
/// use iolite_ports::ModuleName;
/// let sfm = ModuleName::new("/SFM")?;
/// assert_eq!(sfm.port("/disp:o")?.as_str(), "/SFM/disp:o");
/// # Ok::<(), iolite_ports::PortNameError>(())
/// ```
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ModuleName(PortName);

impl ModuleName {
    /// Validates `name` as a module prefix.
    ///
    /// # Errors
    /// [`PortNameError`] when the text is not a valid port name.
    pub fn new(name: &str) -> Result<Self, PortNameError> {
        PortName::new(name).map(Self)
    }

    /// The prefix as text.
    pub fn as_str(&self) -> &str {
        self.0.as_str()
    }

    /// The port `<prefix><suffix>`; the suffix starts with `/` (`/disp:o`).
    ///
    /// # Errors
    /// [`PortNameError`] when the joined name breaks a rule.
    pub fn port(&self, suffix: &str) -> Result<PortName, PortNameError> {
        PortName::new(&format!("{}{suffix}", self.0))
    }
}

impl fmt::Display for ModuleName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

fn validate(name: &str) -> Result<(), PortNameErrorKind> {
    if name.is_empty() {
        return Err(PortNameErrorKind::Empty);
    }
    if !name.starts_with('/') {
        return Err(PortNameErrorKind::MissingLeadingSlash);
    }
    if name.len() > MAX_PORT_NAME_LEN {
        return Err(PortNameErrorKind::TooLong);
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || "/_-.:+@".contains(*c)))
    {
        return Err(PortNameErrorKind::BadCharacter(c));
    }
    if name.contains("//") || (name.len() > 1 && name.ends_with('/')) || name == "/" {
        return Err(PortNameErrorKind::EmptySegment);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accepts_the_names_iol_uses() {
        for name in [
            "/sfm/disp:o",
            "/icub/camcalib/left/out",
            "/SFM/rpc",
            "/iolStateMachineHandler/human:rpc",
            "/icub/cartesianController/right_arm/state:o",
            "/yarpdataplayer/rpc:i",
            "/a",
        ] {
            assert_eq!(PortName::new(name).unwrap().as_str(), name);
        }
    }

    #[test]
    fn rejects_bad_names_with_the_reason() {
        let cases = [
            ("", PortNameErrorKind::Empty),
            ("sfm/disp:o", PortNameErrorKind::MissingLeadingSlash),
            ("/a b", PortNameErrorKind::BadCharacter(' ')),
            ("/ü", PortNameErrorKind::BadCharacter('ü')),
            ("/a//b", PortNameErrorKind::EmptySegment),
            ("/a/", PortNameErrorKind::EmptySegment),
            ("/", PortNameErrorKind::EmptySegment),
            ("/a#b", PortNameErrorKind::BadCharacter('#')),
        ];
        for (name, kind) in cases {
            let err = PortName::new(name).unwrap_err();
            assert_eq!(err.kind, kind, "{name:?}");
            assert!(err.to_string().contains("invalid port name"));
        }
        let long = format!("/{}", "x".repeat(MAX_PORT_NAME_LEN));
        assert_eq!(
            PortName::new(&long).unwrap_err().kind,
            PortNameErrorKind::TooLong
        );
    }

    #[test]
    fn module_prefix_builds_port_names() {
        let m = ModuleName::new("/lbpExtract").unwrap();
        assert_eq!(m.port("/blobs:o").unwrap().as_str(), "/lbpExtract/blobs:o");
        assert!(m.port("blobs").is_ok());
        assert!(m.port("/a b").is_err());
    }
}
