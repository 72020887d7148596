//! Settings files in RON, with errors that name the file, line and column.

use std::path::Path;

use anyhow::Context as _;
use serde::de::DeserializeOwned;

/// Reads `path` as RON into `T`.
///
/// # Errors
/// An unreadable file, or RON that is not a `T`, named with `file:line:column`.
pub fn read_ron<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    ron::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}:{}:{}: {}",
            path.display(),
            e.span.start.line,
            e.span.start.col,
            e.code
        )
    })
}
