//! Module configuration found and merged as YARP's ResourceFinder does, in RON.
//!
//! Order of precedence (later wins): the settings' `Default` (the C++ original's defaults),
//! the RON file named by `--from`, then `--key value` pairs on the command line. The file is
//! looked up as [`ResourceFinder::find`] documents.

use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;
use serde_json::Value as Json;
use thiserror::Error;

/// A configuration problem, with the file and position or the offending flag.
#[derive(Debug, Error)]
#[non_exhaustive]
pub enum ConfigError {
    /// A command-line flag is malformed.
    #[error("bad command line: {0}")]
    Args(String),
    /// The file named by `--from` was not found anywhere on the search path.
    #[error("config file {file:?} not found (looked in: {})", searched.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", "))]
    NotFound {
        /// The requested file.
        file: String,
        /// Every place looked at.
        searched: Vec<PathBuf>,
    },
    /// The file could not be read.
    #[error("cannot read {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not valid RON for these settings.
    #[error("{path}:{line}:{column}: {message}")]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// What is wrong.
        message: String,
    },
    /// A command-line override does not fit the settings.
    #[error("--{key} {value}: {message}")]
    Override {
        /// The key.
        key: String,
        /// The value given.
        value: String,
        /// What is wrong.
        message: String,
    },
}

/// The flags every module takes, as YARP modules do, plus free `--key value` overrides.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ModuleArgs {
    /// `--name /prefix`: renames every port of the module.
    pub name: Option<String>,
    /// `--from file.ron`: the configuration file.
    pub from: Option<String>,
    /// `--context name`: the sub-folder `contexts/<name>/` where `--from` is looked up.
    pub context: Option<String>,
    /// `--domain name`: the isolated set of ports to join (see [`crate::Domain`]).
    pub domain: Option<String>,
    /// `--help` was given.
    pub help: bool,
    /// Every other `--key value` pair, in order; a flag without a value means `true`.
    pub overrides: Vec<(String, String)>,
}

impl ModuleArgs {
    /// The arguments of this process (`std::env::args`), with `--domain` defaulting to
    /// `$IOLITE_DOMAIN`. This is the one place iolite modules read their environment.
    ///
    /// # Errors
    /// As [`ModuleArgs::parse`].
    pub fn from_env() -> Result<Self, ConfigError> {
        let mut args = Self::parse(std::env::args().skip(1))?;
        if args.domain.is_none() {
            args.domain = std::env::var("IOLITE_DOMAIN")
                .ok()
                .filter(|d| !d.is_empty());
        }
        Ok(args)
    }

    /// Parses the arguments after the program name.
    ///
    /// # Errors
    /// [`ConfigError::Args`] for a bare word where a `--key` was expected, or a reserved flag
    /// without its value.
    ///
    /// # Example
    /// ```
    /// use iolite_ports::ModuleArgs;
    /// let args = ModuleArgs::parse(["--name", "/player", "--speed", "2.0", "--loop"])?;
    /// assert_eq!(args.name.as_deref(), Some("/player"));
    /// assert_eq!(args.overrides, vec![("speed".into(), "2.0".into()), ("loop".into(), "true".into())]);
    /// # Ok::<(), iolite_ports::ConfigError>(())
    /// ```
    pub fn parse<I, S>(args: I) -> Result<Self, ConfigError>
    where
        I: IntoIterator<Item = S>,
        S: Into<String>,
    {
        let args: Vec<String> = args.into_iter().map(Into::into).collect();
        let mut out = Self::default();
        let mut i = 0;
        while i < args.len() {
            let arg = &args[i];
            let Some(key) = arg.strip_prefix("--") else {
                return Err(ConfigError::Args(format!(
                    "expected a --key, found {arg:?}"
                )));
            };
            if key == "help" || key == "h" {
                out.help = true;
                i += 1;
                continue;
            }
            let (key, inline) = match key.split_once('=') {
                Some((k, v)) => (k.to_owned(), Some(v.to_owned())),
                None => (key.to_owned(), None),
            };
            if key.is_empty() {
                return Err(ConfigError::Args("empty flag '--'".into()));
            }
            let value = match inline {
                Some(v) => v,
                None => match args.get(i + 1) {
                    Some(next) if !next.starts_with("--") => {
                        i += 1;
                        next.clone()
                    }
                    _ => "true".to_owned(),
                },
            };
            let reserved = ["name", "from", "context", "domain"];
            if reserved.contains(&key.as_str()) && value == "true" && !arg.contains('=') {
                return Err(ConfigError::Args(format!("--{key} needs a value")));
            }
            match key.as_str() {
                "name" => out.name = Some(value),
                "from" => out.from = Some(value),
                "context" => out.context = Some(value),
                "domain" => out.domain = Some(value),
                _ => out.overrides.push((key, value)),
            }
            i += 1;
        }
        Ok(out)
    }
}

/// Finds configuration files on a search path, like YARP's ResourceFinder.
///
/// For `find("player.ron", Some("iol"))` it tries, in order: `player.ron` relative to the
/// current directory (or as given, if absolute), then for each search directory `D`:
/// `D/contexts/iol/player.ron` and `D/player.ron`. [`ResourceFinder::standard`] builds the
/// usual search path.
#[derive(Debug, Clone, Default)]
pub struct ResourceFinder {
    dirs: Vec<PathBuf>,
}

impl ResourceFinder {
    /// A finder over exactly these directories.
    pub fn new(dirs: Vec<PathBuf>) -> Self {
        Self { dirs }
    }

    /// The standard search path, first hit wins:
    /// 1. every directory in `$IOLITE_DATA_DIRS` (`:`-separated),
    /// 2. the user's `$XDG_DATA_HOME/iolite` (default `~/.local/share/iolite`),
    /// 3. `share/iolite` beside the executable's folder (an installed iolite),
    /// 4. the `scripts/` folder of the source tree iolite was built from.
    ///
    /// `env` reads an environment variable; binaries pass `|k| std::env::var(k).ok()`.
    pub fn standard(env: impl Fn(&str) -> Option<String>) -> Self {
        let mut dirs = Vec::new();
        if let Some(list) = env("IOLITE_DATA_DIRS") {
            dirs.extend(list.split(':').filter(|s| !s.is_empty()).map(PathBuf::from));
        }
        match (env("XDG_DATA_HOME"), env("HOME")) {
            (Some(x), _) if !x.is_empty() => dirs.push(PathBuf::from(x).join("iolite")),
            (_, Some(h)) => dirs.push(PathBuf::from(h).join(".local/share/iolite")),
            _ => {}
        }
        if let Ok(exe) = std::env::current_exe()
            && let Some(bin) = exe.parent().and_then(Path::parent)
        {
            dirs.push(bin.join("share/iolite"));
        }
        dirs.push(Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts"));
        Self { dirs }
    }

    /// The directories searched, in order.
    pub fn dirs(&self) -> &[PathBuf] {
        &self.dirs
    }

    /// Finds `file`, looking in `contexts/<context>/` of each directory when a context is
    /// given.
    ///
    /// # Errors
    /// [`ConfigError::NotFound`] listing every place looked at.
    pub fn find(&self, file: &str, context: Option<&str>) -> Result<PathBuf, ConfigError> {
        let mut searched = vec![PathBuf::from(file)];
        if Path::new(file).is_file() {
            return Ok(PathBuf::from(file));
        }
        if !Path::new(file).is_absolute() {
            for dir in &self.dirs {
                if let Some(ctx) = context {
                    searched.push(dir.join("contexts").join(ctx).join(file));
                }
                searched.push(dir.join(file));
            }
            if let Some(hit) = searched.iter().skip(1).find(|p| p.is_file()) {
                log::debug!("config {file:?} found at {}", hit.display());
                return Ok(hit.clone());
            }
        }
        Err(ConfigError::NotFound {
            file: file.to_owned(),
            searched,
        })
    }
}

/// Builds settings from defaults, an optional RON file, and command-line overrides.
///
/// Keys in overrides may be dotted (`camera.fx 240`) to reach nested structs; a key given
/// several times becomes a list. A value that
/// looks like a number, boolean, list, tuple or quoted string is read as RON; anything else
/// is taken as a string, so `--port /icub/head` needs no quotes.
///
/// # Errors
/// [`ConfigError`] naming the file, line and column, or the override, that is wrong.
///
/// # Example
/// ```
/// #[derive(Debug, Default, serde::Serialize, serde::Deserialize, PartialEq)]
/// #[serde(default, deny_unknown_fields)]
/// struct Settings { speed: f64, port: String }
///
/// let overrides = vec![("speed".to_owned(), "2".to_owned()), ("port".to_owned(), "/a/b:o".to_owned())];
/// let s: Settings = iolite_ports::load_settings(None, &overrides)?;
/// assert_eq!(s, Settings { speed: 2.0, port: "/a/b:o".into() });
/// # Ok::<(), iolite_ports::ConfigError>(())
/// ```
pub fn load_settings<T>(
    file: Option<&Path>,
    overrides: &[(String, String)],
) -> Result<T, ConfigError>
where
    T: Serialize + DeserializeOwned + Default,
{
    let Some(path) = file else {
        if overrides.is_empty() {
            return Ok(T::default());
        }
        return merge_overrides::<T>(Json::Object(Default::default()), overrides);
    };
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Io {
        path: path.to_owned(),
        source,
    })?;
    let base: T = parse_file(&text, path)?;
    if overrides.is_empty() {
        return Ok(base);
    }
    // Overrides are merged in JSON, which keeps what RON's own value type loses (enum
    // variants, tuples). Only the fields the file sets are kept, so that an override may
    // name a field by an alias (`--port` for `ports`) without a duplicate.
    let fail = |message: String| ConfigError::Syntax {
        path: path.to_owned(),
        line: 1,
        column: 1,
        message,
    };
    let full = serde_json::to_value(&base).map_err(|e| fail(e.to_string()))?;
    let written: ron::Value = ron_options()
        .from_str(&text)
        .map_err(|e| fail(e.code.to_string()))?;
    merge_overrides::<T>(only_written(full, &written), overrides)
}

/// `full` restricted to the struct fields that `written` (the file as RON) names.
fn only_written(full: Json, written: &ron::Value) -> Json {
    match (full, written) {
        (Json::Object(map), ron::Value::Map(fields)) => Json::Object(
            map.into_iter()
                .filter_map(|(k, v)| {
                    let w = fields.get(&ron::Value::String(k.clone()))?;
                    Some((k, only_written(v, w)))
                })
                .collect(),
        ),
        (other, _) => other,
    }
}

/// Applies `--key value` overrides to `value` and reads the result as `T`.
fn merge_overrides<T: DeserializeOwned>(
    mut value: Json,
    overrides: &[(String, String)],
) -> Result<T, ConfigError> {
    let fail = |key: &str, raw: &str, message: String| ConfigError::Override {
        key: key.to_owned(),
        value: raw.to_owned(),
        message,
    };
    let (last_key, last_raw) = overrides.last().expect("not empty");
    for (i, (key, raw)) in overrides.iter().enumerate() {
        // A key given several times (`--port /a --port /b`) becomes a list.
        let same: Vec<&String> = overrides
            .iter()
            .filter(|(k, _)| k == key)
            .map(|(_, v)| v)
            .collect();
        if same.len() > 1 && overrides.iter().position(|(k, _)| k == key) != Some(i) {
            continue;
        }
        let v = if same.len() > 1 {
            Json::Array(same.iter().map(|v| override_value(v)).collect())
        } else {
            override_value(raw)
        };
        set_path(&mut value, key, v).map_err(|message| fail(key, raw, message))?;
    }
    serde_json::from_value(value).map_err(|e| fail(last_key, last_raw, e.to_string()))
}

/// `settings` with one key (`a` or `a.b` for a nested field) set from its text, as
/// `--key value` sets it: what a module's RPC `set key value` does.
///
/// # Errors
/// [`ConfigError::Override`] for an unknown key or a value of the wrong type.
///
/// # Example
/// ```
/// #[derive(Debug, Default, serde::Serialize, serde::Deserialize, PartialEq)]
/// #[serde(default, deny_unknown_fields)]
/// struct Settings { min_area: u32, name: String }
///
/// let s = iolite_ports::with_setting(&Settings::default(), "min_area", "250")?;
/// assert_eq!(s.min_area, 250);
/// assert_eq!(iolite_ports::setting_text(&s, "min_area").as_deref(), Some("250"));
/// assert!(iolite_ports::with_setting(&s, "max_area", "1").is_err());
/// # Ok::<(), iolite_ports::ConfigError>(())
/// ```
pub fn with_setting<T>(settings: &T, key: &str, raw: &str) -> Result<T, ConfigError>
where
    T: Serialize + DeserializeOwned,
{
    let fail = |message: String| ConfigError::Override {
        key: key.to_owned(),
        value: raw.to_owned(),
        message,
    };
    let mut value = serde_json::to_value(settings).map_err(|e| fail(e.to_string()))?;
    let known = key
        .split('.')
        .try_fold(&value, |node, part| node.get(part))
        .is_some();
    if !known {
        return Err(fail("no such setting".into()));
    }
    set_path(&mut value, key, override_value(raw)).map_err(fail)?;
    serde_json::from_value(value).map_err(|e| fail(e.to_string()))
}

/// The text of one setting (`a` or `a.b`), `None` for an unknown key: what a module's RPC
/// `get key` answers. Numbers and words are plain, text is quoted, groups are JSON.
pub fn setting_text<T: Serialize>(settings: &T, key: &str) -> Option<String> {
    let value = serde_json::to_value(settings).ok()?;
    let node = key
        .split('.')
        .try_fold(&value, |node, part| node.get(part))?;
    Some(match node {
        Json::Null => "None".to_owned(),
        other => other.to_string(),
    })
}

/// Reads the file as `T`, errors positioned as path:line:column.
fn parse_file<T: DeserializeOwned>(text: &str, path: &Path) -> Result<T, ConfigError> {
    ron_options()
        .from_str::<T>(text)
        .map_err(|e| ConfigError::Syntax {
            path: path.to_owned(),
            line: e.span.start.line,
            column: e.span.start.col,
            message: e.code.to_string(),
        })
}

/// RON as iolite reads it: optional settings are written without `Some(..)`.
fn ron_options() -> ron::Options {
    ron::Options::default().with_default_extension(ron::extensions::Extensions::IMPLICIT_SOME)
}

/// An override's value: JSON if it reads as JSON (numbers, `true`, `[1, 2]`, `"text"`),
/// else the text itself (a word, a path, an enum variant).
fn override_value(raw: &str) -> Json {
    serde_json::from_str(raw).unwrap_or_else(|_| Json::String(raw.to_owned()))
}

fn set_path(root: &mut Json, key: &str, value: Json) -> Result<(), String> {
    let mut node = root;
    let parts: Vec<&str> = key.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        if part.is_empty() {
            return Err("empty key segment".into());
        }
        let Json::Object(map) = node else {
            return Err(format!("{} is not a struct", parts[..i].join(".")));
        };
        if i + 1 == parts.len() {
            map.insert((*part).to_owned(), value);
            return Ok(());
        }
        node = map
            .entry((*part).to_owned())
            .or_insert_with(|| Json::Object(Default::default()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::Deserialize;

    #[derive(Debug, Default, Serialize, Deserialize, PartialEq)]
    #[serde(default, deny_unknown_fields)]
    struct Camera {
        fx: f64,
        name: String,
    }

    #[derive(Debug, Serialize, Deserialize, PartialEq)]
    #[serde(default, deny_unknown_fields)]
    struct Settings {
        speed: f64,
        looping: bool,
        port: String,
        camera: Camera,
        list: Vec<i32>,
        dir: Option<String>,
    }

    impl Default for Settings {
        fn default() -> Self {
            Self {
                speed: 1.0,
                looping: false,
                port: "/icub/head/state:o".into(),
                camera: Camera::default(),
                list: vec![1],
                dir: None,
            }
        }
    }

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn defaults_then_file_then_flags() {
        let dir = tempfile::tempdir().unwrap();
        let file = write(
            dir.path(),
            "p.ron",
            "(speed: 3.0, camera: (fx: 200.0), dir: \"/d\")",
        );
        let s: Settings = load_settings(Some(&file), &[]).unwrap();
        assert_eq!(s.speed, 3.0);
        assert_eq!(s.camera.fx, 200.0);
        assert_eq!(s.port, "/icub/head/state:o");
        assert_eq!(s.dir.as_deref(), Some("/d"));
        let flags = vec![
            ("speed".to_owned(), "0.5".to_owned()),
            ("camera.name".to_owned(), "left".to_owned()),
            ("looping".to_owned(), "true".to_owned()),
            ("list".to_owned(), "[4, 5]".to_owned()),
            ("dir".to_owned(), "/e".to_owned()),
        ];
        let s: Settings = load_settings(Some(&file), &flags).unwrap();
        assert_eq!(s.speed, 0.5);
        assert_eq!(
            s.camera,
            Camera {
                fx: 200.0,
                name: "left".into()
            }
        );
        assert!(s.looping);
        assert_eq!(s.list, vec![4, 5]);
        assert_eq!(s.dir.as_deref(), Some("/e"));
    }

    #[test]
    fn bad_file_reports_path_line_column() {
        let dir = tempfile::tempdir().unwrap();
        let file = write(dir.path(), "bad.ron", "(\n  speed: 3.0,\n  sped: 1.0,\n)");
        let err = load_settings::<Settings>(Some(&file), &[]).unwrap_err();
        let text = err.to_string();
        assert!(text.contains("bad.ron:3:"), "{text}");
        let file = write(dir.path(), "syntax.ron", "(speed: 3.0");
        let err = load_settings::<Settings>(Some(&file), &[]).unwrap_err();
        assert!(matches!(err, ConfigError::Syntax { .. }), "{err}");
    }

    #[test]
    fn bad_override_names_the_flag() {
        let err = load_settings::<Settings>(None, &[("nope".into(), "1".into())]).unwrap_err();
        assert!(err.to_string().starts_with("--nope 1:"), "{err}");
        let err = load_settings::<Settings>(None, &[("speed".into(), "fast".into())]).unwrap_err();
        assert!(matches!(err, ConfigError::Override { .. }));
    }

    #[test]
    fn args_parse_reserved_and_free_flags() {
        let a =
            ModuleArgs::parse(["--from", "x.ron", "--context", "iol", "--k=v", "--flag"]).unwrap();
        assert_eq!(a.from.as_deref(), Some("x.ron"));
        assert_eq!(a.context.as_deref(), Some("iol"));
        assert_eq!(
            a.overrides,
            vec![("k".into(), "v".into()), ("flag".into(), "true".into())]
        );
        assert!(ModuleArgs::parse(["stray"]).is_err());
        assert!(ModuleArgs::parse(["--name"]).is_err());
        assert!(ModuleArgs::parse(["--speed", "-1.5"]).is_ok());
    }

    #[test]
    fn finder_prefers_context_folders_in_order() {
        let a = tempfile::tempdir().unwrap();
        let b = tempfile::tempdir().unwrap();
        std::fs::create_dir_all(b.path().join("contexts/iol")).unwrap();
        write(&b.path().join("contexts/iol"), "m.ron", "()");
        write(a.path(), "m.ron", "()");
        let finder = ResourceFinder::new(vec![a.path().into(), b.path().into()]);
        assert_eq!(finder.find("m.ron", None).unwrap(), a.path().join("m.ron"));
        assert_eq!(
            finder.find("m.ron", Some("iol")).unwrap(),
            a.path().join("m.ron"),
            "the first directory wins even without the context folder"
        );
        let err = finder.find("missing.ron", Some("iol")).unwrap_err();
        assert!(
            err.to_string().contains("contexts/iol/missing.ron"),
            "{err}"
        );
    }
}
