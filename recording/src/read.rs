//! Opening a recording: finding its parts and loading them.

use std::fs::{self, File};
use std::io::{self, BufReader};
use std::path::{Path, PathBuf};

use thiserror::Error;

use crate::data::{Entry, Payload, parse_data};
use crate::frame::{Frame, LoadError};
use crate::info::{Info, ParseError, PartKind};

/// The name of the file describing a part.
pub const INFO_FILE: &str = "info.log";
/// The name of the file listing a part's messages.
pub const DATA_FILE: &str = "data.log";

/// An error opening a recording or one of its parts.
#[derive(Debug, Error)]
pub enum OpenError {
    /// A folder or file could not be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// The folder or file.
        path: PathBuf,
        /// What the operating system said.
        #[source]
        source: io::Error,
    },
    /// The root is not a folder.
    #[error("{} is not a folder", path.display())]
    NotAFolder {
        /// The path given as root.
        path: PathBuf,
    },
    /// `info.log` or `data.log` is malformed.
    #[error(transparent)]
    Parse(#[from] ParseError),
    /// No folder under the root holds both `info.log` and `data.log`.
    #[error(
        "no recording part (a folder holding info.log and data.log) found in {}",
        root.display()
    )]
    NoParts {
        /// The root searched.
        root: PathBuf,
    },
    /// Two folders map to the same part name (such as `cam_left` and `cam/left`).
    #[error(
        "two parts are both named `{name}`: {} and {}",
        first.display(),
        second.display()
    )]
    DuplicateName {
        /// The shared name.
        name: String,
        /// One folder.
        first: PathBuf,
        /// The other folder.
        second: PathBuf,
    },
}

fn io_error(path: &Path) -> impl FnOnce(io::Error) -> OpenError + '_ {
    move |source| OpenError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// One recorded port: a folder holding `info.log`, `data.log` and, for images, the frames.
#[derive(Debug, Clone)]
pub struct Part {
    /// The part's name: its folder's path relative to the recording root, components
    /// joined with `_` (the root folder's own name when the root itself is the part).
    pub name: String,
    /// The part's folder.
    pub dir: PathBuf,
    /// The contents of `info.log`.
    pub info: Info,
    /// The lines of `data.log`, in file order.
    pub entries: Vec<Entry>,
}

impl Part {
    /// Loads the part in folder `dir`, under the given name.
    pub fn load(dir: impl AsRef<Path>, name: impl Into<String>) -> Result<Part, OpenError> {
        let dir = dir.as_ref();
        let info_path = dir.join(INFO_FILE);
        let file = File::open(&info_path).map_err(io_error(&info_path))?;
        let info = Info::parse(BufReader::new(file), &info_path)?;
        let data_path = dir.join(DATA_FILE);
        let file = File::open(&data_path).map_err(io_error(&data_path))?;
        let entries = parse_data(BufReader::new(file), &data_path, &info)?;
        Ok(Part {
            name: name.into(),
            dir: dir.to_path_buf(),
            info,
            entries,
        })
    }

    /// The port to republish on: the first port listed in `info.log`.
    pub fn port(&self) -> Option<&str> {
        self.info.port()
    }

    /// What the part holds.
    pub fn kind(&self) -> PartKind {
        self.info.kind
    }

    /// The number of entries.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the part has no entries.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The first time column of every entry, in file order (for [`crate::nearest`] and
    /// [`crate::latest_at_or_before`], which expect them sorted).
    pub fn stamps(&self) -> Vec<f64> {
        self.entries.iter().map(|e| e.stamp).collect()
    }

    /// The smallest and largest first-column stamps, `None` without entries.
    pub fn time_range(&self) -> Option<(f64, f64)> {
        self.entries.iter().fold(None, |range, e| match range {
            None => Some((e.stamp, e.stamp)),
            Some((lo, hi)) => Some((f64::min(lo, e.stamp), f64::max(hi, e.stamp))),
        })
    }

    /// The full path of the file of entry `index`, for entries stored in files.
    pub fn file_path(&self, index: usize) -> Option<PathBuf> {
        match &self.entries.get(index)?.payload {
            Payload::Image { file, .. } => Some(self.dir.join(file)),
            Payload::Bottle(_) => None,
        }
    }

    /// Loads and decodes the frame of entry `index` of an image part.
    pub fn load_image(&self, index: usize) -> Result<Frame, LoadError> {
        if !matches!(self.info.kind, PartKind::Image { .. }) {
            return Err(LoadError::NotAnImage {
                part: self.name.clone(),
                kind: self.info.kind,
            });
        }
        let path = self
            .file_path(index)
            .ok_or_else(|| LoadError::NoSuchEntry {
                part: self.name.clone(),
                index,
                len: self.entries.len(),
            })?;
        Frame::read_file(path)
    }
}

/// Whether `dir` holds both `info.log` and `data.log`.
pub fn is_part_dir(dir: &Path) -> bool {
    dir.join(INFO_FILE).is_file() && dir.join(DATA_FILE).is_file()
}

/// Finds the parts under `root` without loading them: `(name, folder)` pairs sorted by name.
///
/// Every folder under `root` (at any depth) holding both `info.log` and `data.log` is a
/// part, named by its path relative to `root` with components joined by `_`. If `root`
/// itself is a part, it is named after the root folder. Symbolic links to folders are not
/// followed (the root itself may be one).
pub fn discover_parts(root: impl AsRef<Path>) -> Result<Vec<(String, PathBuf)>, OpenError> {
    let root = root.as_ref();
    let meta = fs::metadata(root).map_err(io_error(root))?;
    if !meta.is_dir() {
        return Err(OpenError::NotAFolder {
            path: root.to_path_buf(),
        });
    }
    let mut found: Vec<(String, PathBuf)> = Vec::new();
    if is_part_dir(root) {
        found.push((root_name(root), root.to_path_buf()));
    }
    let mut stack: Vec<(PathBuf, Vec<String>)> = vec![(root.to_path_buf(), Vec::new())];
    while let Some((dir, components)) = stack.pop() {
        let read = fs::read_dir(&dir).map_err(io_error(&dir))?;
        for entry in read {
            let entry = entry.map_err(io_error(&dir))?;
            let file_type = entry.file_type().map_err(io_error(&entry.path()))?;
            if !file_type.is_dir() {
                continue;
            }
            let path = entry.path();
            let mut components = components.clone();
            components.push(entry.file_name().to_string_lossy().into_owned());
            if is_part_dir(&path) {
                found.push((components.join("_"), path.clone()));
            }
            stack.push((path, components));
        }
    }
    found.sort_by(|a, b| a.0.cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
    for pair in found.windows(2) {
        if pair[0].0 == pair[1].0 {
            return Err(OpenError::DuplicateName {
                name: pair[0].0.clone(),
                first: pair[0].1.clone(),
                second: pair[1].1.clone(),
            });
        }
    }
    Ok(found)
}

/// The name of a root folder that is itself a part.
fn root_name(root: &Path) -> String {
    let named = |p: &Path| p.file_name().map(|n| n.to_string_lossy().into_owned());
    named(root)
        .or_else(|| fs::canonicalize(root).ok().as_deref().and_then(named))
        .unwrap_or_else(|| "part".to_owned())
}

/// A whole recording: every part found under a root folder.
#[derive(Debug, Clone)]
pub struct Recording {
    /// The folder the recording was opened from.
    pub root: PathBuf,
    /// The parts, sorted by name.
    pub parts: Vec<Part>,
}

impl Recording {
    /// Finds (see [`discover_parts`]) and loads every part under `root`. An error if no part
    /// is found or any part is malformed.
    pub fn open(root: impl AsRef<Path>) -> Result<Recording, OpenError> {
        let root = root.as_ref();
        let found = discover_parts(root)?;
        if found.is_empty() {
            return Err(OpenError::NoParts {
                root: root.to_path_buf(),
            });
        }
        let parts = found
            .into_iter()
            .map(|(name, dir)| Part::load(dir, name))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Recording {
            root: root.to_path_buf(),
            parts,
        })
    }

    /// The part with this name.
    pub fn part(&self, name: &str) -> Option<&Part> {
        self.parts
            .binary_search_by(|p| p.name.as_str().cmp(name))
            .ok()
            .map(|i| &self.parts[i])
            .or_else(|| self.parts.iter().find(|p| p.name == name))
    }

    /// The part recorded from `port`: the first (by name) whose port to republish on
    /// ([`Part::port`]) is `port`, else the first that lists `port` at all.
    pub fn find_by_port(&self, port: &str) -> Option<&Part> {
        self.parts
            .iter()
            .find(|p| p.port() == Some(port))
            .or_else(|| {
                self.parts
                    .iter()
                    .find(|p| p.info.ports.iter().any(|q| q == port))
            })
    }

    /// The part names, in order.
    pub fn names(&self) -> impl Iterator<Item = &str> {
        self.parts.iter().map(|p| p.name.as_str())
    }

    /// The smallest and largest first-column stamps over all parts, `None` if no part has
    /// entries.
    pub fn time_range(&self) -> Option<(f64, f64)> {
        self.parts
            .iter()
            .filter_map(Part::time_range)
            .reduce(|(a, b), (c, d)| (a.min(c), b.max(d)))
    }
}
