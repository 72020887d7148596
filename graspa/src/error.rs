//! The one error type of the crate's readers and scorers.

use std::path::PathBuf;

use thiserror::Error;

/// Why GRASPA data could not be read or scored.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum GraspaError {
    /// A file or folder could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Read {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A file is not what GRASPA's layout says it is.
    #[error("{}: {what}", path.display())]
    Malformed {
        /// The file.
        path: PathBuf,
        /// What is wrong, and where.
        what: String,
    },
    /// An experiment folder lacks a part the score needs.
    #[error("{}: {what}", path.display())]
    Missing {
        /// The folder.
        path: PathBuf,
        /// What is missing, and what was looked for.
        what: String,
    },
    /// The IK solver failed on a pose.
    #[error("IK of {pose}: {message}")]
    Ik {
        /// The pose's name.
        pose: String,
        /// The solver's error.
        message: String,
    },
    /// A grasp planner failed or answered something that is not a plan.
    #[error("grasp planner {0}")]
    Planner(String),
    /// An option is out of range.
    #[error("{0}")]
    Invalid(String),
}
