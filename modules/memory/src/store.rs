//! The database file: RON that says who wrote it, so that a file of anyone else's is never
//! read as a database nor overwritten.
//!
//! ```ron
//! (
//!     written_by: "iolite memory",
//!     version: 1,
//!     next_id: 2,
//!     objects: [
//!         (
//!             id: 0,
//!             props: [("name", "octopus"), ("position_3d", "(-0.3 0.1 0.05)")],
//!         ),
//!         (
//!             id: 1,
//!             props: [("name", "car"), ("label", "\"two words\"")],
//!         ),
//!     ],
//! )
//! ```
//!
//! Each value is kept in YARP's text form, as a Bottle prints it, so every value reads back
//! as it was. A save writes a temporary file beside the database and renames it over the
//! old one: a crash leaves either the old file or the new one, never half of one.

use std::collections::BTreeMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use iolite_ports::{Bottle, Value};
use serde::{Deserialize, Serialize};

use crate::database::{Database, ID, Id, Property};

/// What the `written_by` field of every database file says.
pub const WRITTEN_BY: &str = "iolite memory";

/// The layout of the file this module writes.
const VERSION: u32 = 1;

/// The file as it is written.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct DbFile {
    written_by: String,
    version: u32,
    next_id: Id,
    objects: Vec<StoredObject>,
}

/// One object in the file: its properties' values in YARP text.
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StoredObject {
    id: Id,
    props: Vec<(String, String)>,
}

/// Why the database file could not be read or written.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StoreError {
    /// The file could not be read.
    #[error("cannot read {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file (or its temporary twin) could not be written.
    #[error("cannot write {path}")]
    Write {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a database of this module: it is left alone.
    #[error(
        "{path}:{line}:{column}: not an {WRITTEN_BY} database ({message}); \
         refusing to read or overwrite it"
    )]
    NotOurs {
        /// The file.
        path: PathBuf,
        /// 1-based line of the first thing that does not fit.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What does not fit.
        message: String,
    },
    /// The file has the database's layout but another writer.
    #[error(
        "{path} was written by {found:?}, not by {WRITTEN_BY}; refusing to read or overwrite it"
    )]
    WrittenBy {
        /// The file.
        path: PathBuf,
        /// Its `written_by`.
        found: String,
    },
    /// The file is a database of a layout this build does not know.
    #[error("{path} is a version {found} database; this build reads version {VERSION}")]
    Version {
        /// The file.
        path: PathBuf,
        /// Its `version`.
        found: u32,
    },
    /// The file is one of ours but does not hold together (edited by hand, say).
    #[error("{path}: object {id}: {problem}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The object at fault.
        id: Id,
        /// What is wrong with it.
        problem: String,
    },
}

/// The database in the file's text, `path` naming it in errors.
fn parse(text: &str, path: &Path) -> Result<Database, StoreError> {
    let file: DbFile = ron::from_str(text).map_err(|e| StoreError::NotOurs {
        path: path.to_owned(),
        line: e.span.start.line,
        column: e.span.start.col,
        message: e.code.to_string(),
    })?;
    if file.written_by != WRITTEN_BY {
        return Err(StoreError::WrittenBy {
            path: path.to_owned(),
            found: file.written_by,
        });
    }
    if file.version != VERSION {
        return Err(StoreError::Version {
            path: path.to_owned(),
            found: file.version,
        });
    }
    let mut objects = BTreeMap::new();
    for object in file.objects {
        let id = object.id;
        let invalid = |problem: String| StoreError::Invalid {
            path: path.to_owned(),
            id,
            problem,
        };
        if !(0..file.next_id).contains(&id) {
            return Err(invalid(format!(
                "the id is not in 0..{} (next_id)",
                file.next_id
            )));
        }
        let mut props: Vec<Property> = Vec::with_capacity(object.props.len());
        for (name, text) in object.props {
            if name == ID || props.iter().any(|(n, _)| *n == name) {
                return Err(invalid(format!(
                    "property {name:?} is reserved or repeated"
                )));
            }
            let value = single_value(&text)
                .ok_or_else(|| invalid(format!("{name:?}: {text:?} is not one Bottle value")))?;
            props.push((name, value));
        }
        if objects.insert(id, props).is_some() {
            return Err(invalid("the id appears twice".into()));
        }
    }
    Ok(Database::from_parts(file.next_id, objects))
}

/// The one value that `text` holds in YARP text.
fn single_value(text: &str) -> Option<Value> {
    let mut values = Bottle::parse(text).ok()?.into_values();
    (values.len() == 1).then(|| values.pop()).flatten()
}

/// The database as the file's text.
fn render(db: &Database) -> String {
    let file = DbFile {
        written_by: WRITTEN_BY.to_owned(),
        version: VERSION,
        next_id: db.next_id(),
        objects: db
            .objects()
            .map(|(id, props)| StoredObject {
                id,
                props: props
                    .iter()
                    .map(|(n, v)| (n.clone(), v.to_string()))
                    .collect(),
            })
            .collect(),
    };
    let pretty = ron::ser::PrettyConfig::default().depth_limit(3);
    ron::ser::to_string_pretty(&file, pretty).expect("strings and integers always serialise")
}

impl Database {
    /// Reads the database in `path`; `Ok(None)` when there is no such file.
    ///
    /// # Errors
    /// [`StoreError::NotOurs`], [`StoreError::WrittenBy`] or [`StoreError::Version`] when
    /// the file is not a database this module wrote; [`StoreError::Invalid`] when it is one
    /// but does not hold together; [`StoreError::Read`].
    pub fn load(path: &Path) -> Result<Option<Self>, StoreError> {
        match std::fs::read_to_string(path) {
            Ok(text) => parse(&text, path).map(Some),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(StoreError::Read {
                path: path.to_owned(),
                source,
            }),
        }
    }

    /// Writes the database to `path`, atomically: a temporary file beside it, flushed to
    /// disk, then renamed over it.
    ///
    /// # Errors
    /// As [`Database::load`] when `path` holds a file this module did not write (which is
    /// left untouched); [`StoreError::Write`].
    pub fn save(&self, path: &Path) -> Result<(), StoreError> {
        Self::load(path)?;
        write_atomically(path, render(self).as_bytes())?;
        log::debug!("saved {} objects to {}", self.len(), path.display());
        Ok(())
    }
}

/// Writes `bytes` to a temporary file beside `path`, flushes it to disk and renames it to
/// `path`; on failure the temporary file is removed.
fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), StoreError> {
    let write_err = |path: &Path| {
        let path = path.to_owned();
        move |source| StoreError::Write { path, source }
    };
    let name = path.file_name().ok_or_else(|| {
        write_err(path)(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "the path names no file",
        ))
    })?;
    let temp = path.with_file_name(format!(
        ".{}.{}.tmp",
        name.to_string_lossy(),
        std::process::id()
    ));
    let written = std::fs::File::create(&temp)
        .and_then(|mut f| {
            f.write_all(bytes)?;
            f.sync_all()
        })
        .map_err(write_err(&temp))
        .and_then(|()| std::fs::rename(&temp, path).map_err(write_err(path)));
    if written.is_err() {
        // Best effort: the error that matters is the one returned.
        let _ = std::fs::remove_file(&temp);
    }
    written
}

#[cfg(test)]
mod tests {
    use super::*;
    use iolite_ports::Vocab;

    fn sample() -> Database {
        let mut db = Database::new();
        let props = |text: &str| -> Vec<Property> {
            Bottle::parse(text)
                .unwrap()
                .iter()
                .map(|p| {
                    let p = p.as_list().unwrap();
                    (p.get(0).unwrap().to_string(), p.get(1).unwrap().clone())
                })
                .collect()
        };
        db.add(props(
            r#"(name octopus) (position_3d (-0.3 0.1 0.05)) (box (10 20 30 40)) (score 0.9) (label "two words")"#,
        ))
        .unwrap();
        db.add(props(r#"(name "12") (count 3) (raw {1 2 255})"#))
            .unwrap();
        db.add(Vec::new()).unwrap();
        db.remove(2).unwrap();
        db.set(
            1,
            vec![("kind".into(), Value::Vocab(Vocab::new("obj").unwrap()))],
        )
        .unwrap();
        db
    }

    #[test]
    fn the_file_reads_back_as_written() {
        let db = sample();
        let text = render(&db);
        assert!(text.contains(r#"written_by: "iolite memory""#), "{text}");
        let back = parse(&text, Path::new("mem.ron")).unwrap();
        assert_eq!(back, db);
        assert_eq!(back.next_id(), 3);
    }

    #[test]
    fn persistence_round_trip_through_a_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("memory.ron");
        assert_eq!(Database::load(&path).unwrap(), None);
        let db = sample();
        db.save(&path).unwrap();
        let mut back = Database::load(&path).unwrap().unwrap();
        assert_eq!(back, db);
        assert_eq!(back.add(Vec::new()).unwrap(), 3, "ids go on after a reload");
        back.save(&path).unwrap();
        assert_eq!(Database::load(&path).unwrap().unwrap(), back);
    }

    #[test]
    fn a_foreign_file_is_neither_read_nor_overwritten() {
        let dir = tempfile::tempdir().unwrap();
        let foreign = [
            "[object]\nname octopus\n",
            "(objects: [])",
            r#"(written_by: "someone", version: 1, next_id: 0, objects: [])"#,
            r#"(written_by: "iolite memory", version: 9, next_id: 0, objects: [])"#,
            "",
        ];
        for (i, text) in foreign.into_iter().enumerate() {
            let path = dir.path().join(format!("other{i}.ini"));
            std::fs::write(&path, text).unwrap();
            let refused = Database::load(&path).unwrap_err();
            assert!(
                matches!(
                    refused,
                    StoreError::NotOurs { .. }
                        | StoreError::WrittenBy { .. }
                        | StoreError::Version { .. }
                ),
                "{text:?}: {refused}"
            );
            assert!(sample().save(&path).is_err());
            assert_eq!(std::fs::read_to_string(&path).unwrap(), text, "untouched");
        }
        let path = dir.path().join("other0.ini");
        let message = Database::load(&path).unwrap_err().to_string();
        assert!(message.contains("other0.ini:1:"), "{message}");
        assert!(message.contains("refusing"), "{message}");
    }

    #[test]
    fn an_inconsistent_database_is_refused() {
        let head = r#"(written_by: "iolite memory", version: 1, next_id: 2, objects: ["#;
        for (objects, why) in [
            (r#"(id: 2, props: [])"#, "not in 0..2"),
            (r#"(id: 0, props: []), (id: 0, props: [])"#, "twice"),
            (r#"(id: 0, props: [("id", "3")])"#, "reserved"),
            (r#"(id: 0, props: [("p", "1"), ("p", "2")])"#, "repeated"),
            (r#"(id: 0, props: [("p", "(1 2")])"#, "one Bottle value"),
            (r#"(id: 0, props: [("p", "1 2")])"#, "one Bottle value"),
        ] {
            let text = format!("{head}{objects}])");
            let e = parse(&text, Path::new("m.ron")).unwrap_err();
            assert!(
                matches!(e, StoreError::Invalid { .. }) && e.to_string().contains(why),
                "{objects}: {e}"
            );
        }
    }

    #[test]
    fn save_replaces_the_file_atomically() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("memory.ron");
        let mut db = sample();
        db.save(&path).unwrap();
        // A second name for the first file: a save that wrote in place would change it too.
        let first = dir.path().join("first.ron");
        std::fs::hard_link(&path, &first).unwrap();
        let before = std::fs::read_to_string(&first).unwrap();
        db.clear();
        db.save(&path).unwrap();
        assert_eq!(std::fs::read_to_string(&first).unwrap(), before);
        assert_eq!(Database::load(&path).unwrap().unwrap(), db);
        let mut names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        names.sort();
        assert_eq!(names, ["first.ron", "memory.ron"], "no temporary file left");
    }

    #[test]
    fn a_failed_write_leaves_no_temporary_file() {
        let dir = tempfile::tempdir().unwrap();
        // A non-empty directory where the file should be: the rename fails.
        let path = dir.path().join("memory.ron");
        std::fs::create_dir_all(path.join("inside")).unwrap();
        let e = write_atomically(&path, b"()").unwrap_err();
        assert!(matches!(e, StoreError::Write { .. }), "{e}");
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
        assert!(matches!(
            sample().save(&path).unwrap_err(),
            StoreError::Read { .. }
        ));
    }
}
