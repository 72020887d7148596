//! The `memory` module: the database behind an RPC port, kept in a RON file.

use std::path::{Path, PathBuf};
use std::time::Duration;

use iolite_ports::{Bottle, Context, Module, ModuleError, Reply, Value, reply_to};
use serde::{Deserialize, Serialize};

use crate::database::{Database, ID, Id, Property};
use crate::rpc::{MemoryCommand, parse};

/// The module's settings (OPC's `--db`, `--no-load-db`, `--no-save-db`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MemorySettings {
    /// The database file (RON), relative to the working directory; `None` keeps the
    /// database in memory only.
    pub db: Option<String>,
    /// Start empty instead of reading `db` (a foreign file there is still refused when the
    /// database would be saved over it).
    #[serde(alias = "no-load-db")]
    pub no_load_db: bool,
    /// Do not write `db` on exit (`save` still writes it).
    #[serde(alias = "no-save-db")]
    pub no_save_db: bool,
}

/// The module.
#[derive(Debug)]
pub struct MemoryModule {
    db: Database,
    file: Option<PathBuf>,
    save_on_close: bool,
}

fn ack(values: impl IntoIterator<Item = Value>) -> Reply {
    Reply::Send(iolite_ports::ack(values))
}

/// `(p v)`.
fn pair(name: &str, value: Value) -> Value {
    Value::List(Bottle::new().with(name).with(value))
}

/// `((id N) (p v) ...)`.
fn object(id: Id, props: &[Property]) -> Value {
    let mut b = Bottle::new().with(pair(ID, Value::Int(id)));
    b.extend(props.iter().map(|(n, v)| pair(n, v.clone())));
    Value::List(b)
}

/// `(id (N ...))`.
fn ids(ids: Vec<Id>) -> Value {
    pair(ID, Value::List(ids.into_iter().map(Value::Int).collect()))
}

impl MemoryModule {
    /// A module over `db`, saved to `file` when `save_on_close`.
    fn new(db: Database, file: Option<PathBuf>, save_on_close: bool) -> Self {
        Self {
            db,
            file,
            save_on_close,
        }
    }

    fn answer(&mut self, cmd: MemoryCommand) -> Result<Reply, String> {
        let db = &mut self.db;
        let fail = |e: crate::DbError| e.to_string();
        Ok(match cmd {
            MemoryCommand::Add(props) => ack([pair(ID, Value::Int(db.add(props).map_err(fail)?))]),
            MemoryCommand::Get { id, props: None } => ack([object(id, db.get(id).map_err(fail)?)]),
            MemoryCommand::Get {
                id,
                props: Some(names),
            } => {
                let have = db.get(id).map_err(fail)?;
                let wanted = names.iter().filter_map(|name| {
                    if name == ID {
                        return Some(pair(ID, Value::Int(id)));
                    }
                    let (n, v) = have.iter().find(|(n, _)| n == name)?;
                    Some(pair(n, v.clone()))
                });
                ack([Value::List(wanted.collect())])
            }
            MemoryCommand::Set { id, props } => {
                db.set(id, props).map_err(fail)?;
                ack([])
            }
            MemoryCommand::Del { id, props: None } => {
                db.remove(id).map_err(fail)?;
                ack([])
            }
            MemoryCommand::Del {
                id,
                props: Some(names),
            } => {
                db.remove_props(id, &names).map_err(fail)?;
                ack([])
            }
            MemoryCommand::DelAll => {
                db.clear();
                ack([])
            }
            MemoryCommand::Ask(query) => ack([ids(db.ask(&query))]),
            MemoryCommand::Save(path) => {
                let path = path
                    .map(PathBuf::from)
                    .or_else(|| self.file.clone())
                    .ok_or("no db file is set: save PATH")?;
                self.db.save(&path).map_err(|e| error_text(&e))?;
                log::info!("saved {} objects to {}", self.db.len(), path.display());
                ack([])
            }
            MemoryCommand::Dump => ack(db.objects().map(|(id, props)| object(id, props))),
        })
    }
}

/// An error with its sources, `a: b: c`.
fn error_text(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut source = e.source();
    while let Some(s) = source {
        text = format!("{text}: {s}");
        source = s.source();
    }
    text
}

/// The database to start with, from `file` unless `load` is false; the file is checked to
/// be one of ours whenever it will be read or written.
fn open(file: Option<&Path>, load: bool, save: bool) -> Result<Database, crate::StoreError> {
    let Some(path) = file.filter(|_| load || save) else {
        return Ok(Database::new());
    };
    let found = Database::load(path)?;
    Ok(match found {
        Some(db) if load => {
            log::info!(
                "loaded {} objects from {} (next id {})",
                db.len(),
                path.display(),
                db.next_id()
            );
            db
        }
        Some(_) => Database::new(),
        None => {
            log::info!("{} does not exist yet: starting empty", path.display());
            Database::new()
        }
    })
}

impl Module for MemoryModule {
    type Settings = MemorySettings;
    const DEFAULT_NAME: &'static str = "/memory";

    fn configure(_ctx: &Context, s: MemorySettings) -> Result<Self, ModuleError> {
        let file = s.db.map(PathBuf::from);
        let db = open(file.as_deref(), !s.no_load_db, !s.no_save_db)?;
        Ok(Self::new(db, file, !s.no_save_db))
    }

    fn period(&self) -> Option<Duration> {
        None
    }

    fn respond(&mut self, _ctx: &Context, command: &Bottle) -> Reply {
        reply_to(parse(command), |cmd| self.answer(cmd))
    }

    fn help(&self) -> Vec<String> {
        [
            "add ((p v) ...)",
            "get ((id N) [(propSet (p ...))])",
            "set ((id N) (p v) ...)",
            "del ((id N) [(propSet (p ...))]) | del (all)",
            "ask ((p op v) [&&|| (p op v)] ...) | ask (all)",
            "save [PATH]",
            "dump",
        ]
        .map(String::from)
        .to_vec()
    }

    fn close(&mut self, _ctx: &Context) -> Result<(), ModuleError> {
        match &self.file {
            Some(path) if self.save_on_close => {
                self.db.save(path)?;
                log::info!("saved {} objects to {}", self.db.len(), path.display());
            }
            _ => {}
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn module() -> MemoryModule {
        MemoryModule::new(Database::new(), None, false)
    }

    fn call(m: &mut MemoryModule, text: &str) -> String {
        let reply = reply_to(parse(&Bottle::parse(text).unwrap()), |cmd| m.answer(cmd));
        match reply {
            Reply::Send(b) => b.to_string(),
            other => panic!("{text}: {other:?}"),
        }
    }

    #[test]
    fn answers_in_opcs_wire_form() {
        let mut m = module();
        assert_eq!(
            call(
                &mut m,
                "[add] ((name octopus) (position_3d (-0.3 0.1 0.05)))"
            ),
            "[ack] (id 0)"
        );
        assert_eq!(call(&mut m, "add ((name car) (size 0.15))"), "[ack] (id 1)");
        assert_eq!(
            call(&mut m, "[get] ((id 0))"),
            "[ack] ((id 0) (name octopus) (position_3d (-0.3 0.1 0.05)))"
        );
        assert_eq!(
            call(&mut m, "[get] ((id 0) (propSet (position_3d id absent)))"),
            "[ack] ((position_3d (-0.3 0.1 0.05)) (id 0))"
        );
        assert_eq!(call(&mut m, "[set] ((id 0) (size 0.08))"), "[ack]");
        assert_eq!(call(&mut m, "[ask] ((size < 0.1))"), "[ack] (id (0))");
        assert_eq!(
            call(&mut m, "[ask] ((name == car) || (size <= 0.08))"),
            "[ack] (id (0 1))"
        );
        assert_eq!(call(&mut m, "[ask] ((name == cup))"), "[ack] (id ())");
        assert_eq!(call(&mut m, "[del] ((id 0) (propSet (size)))"), "[ack]");
        assert_eq!(call(&mut m, "[ask] ((size < 0.1))"), "[ack] (id ())");
        assert_eq!(
            call(&mut m, "dump"),
            "[ack] ((id 0) (name octopus) (position_3d (-0.3 0.1 0.05))) ((id 1) (name car) (size 0.15))"
        );
        assert_eq!(call(&mut m, "[del] ((id 0))"), "[ack]");
        assert_eq!(call(&mut m, "[ask] (all)"), "[ack] (id (1))");
        assert_eq!(call(&mut m, "[del] (all)"), "[ack]");
        assert_eq!(call(&mut m, "dump"), "[ack]");
        assert_eq!(call(&mut m, "[add] ()"), "[ack] (id 2)");
    }

    #[test]
    fn refusals_are_nacks() {
        let mut m = module();
        assert_eq!(call(&mut m, "[get] ((id 4))"), r#"[nack] "unknown id 4""#);
        assert_eq!(
            call(&mut m, "[set] ((id 4) (p 1))"),
            r#"[nack] "unknown id 4""#
        );
        assert_eq!(call(&mut m, "[del] ((id 4))"), r#"[nack] "unknown id 4""#);
        assert!(call(&mut m, "[add] ((id 4))").contains("reserved"));
        assert!(call(&mut m, "[ask] ((p ~ 1))").contains("unknown operator"));
        assert!(call(&mut m, "[add] (p 1)").starts_with("[nack]"));
        assert!(call(&mut m, "save").contains("no db file"));
        assert_eq!(
            call(&mut m, "[ask] (all)"),
            "[ack] (id ())",
            "nothing changed"
        );
    }

    #[test]
    fn settings_take_opcs_flag_names_too() {
        let flags = |pairs: &[(&str, &str)]| -> MemorySettings {
            let pairs: Vec<_> = pairs
                .iter()
                .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
                .collect();
            iolite_ports::load_settings(None, &pairs).unwrap()
        };
        let want = MemorySettings {
            db: Some("/tmp/m.ron".into()),
            no_load_db: true,
            no_save_db: true,
        };
        let ours = [
            ("db", "/tmp/m.ron"),
            ("no_load_db", "true"),
            ("no_save_db", "true"),
        ];
        let opcs = [
            ("db", "/tmp/m.ron"),
            ("no-load-db", "true"),
            ("no-save-db", "true"),
        ];
        assert_eq!(flags(&ours), want);
        assert_eq!(flags(&opcs), want);
        assert_eq!(flags(&[]), MemorySettings::default());
    }

    #[test]
    fn saves_and_reopens_its_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("memory.ron");
        let mut m = MemoryModule::new(
            open(Some(&path), true, true).unwrap(),
            Some(path.clone()),
            true,
        );
        call(&mut m, "add ((name octopus))");
        assert_eq!(call(&mut m, "save"), "[ack]");
        let copy = dir.path().join("copy.ron");
        assert_eq!(
            call(&mut m, &format!("save \"{}\"", copy.display())),
            "[ack]"
        );
        assert_eq!(
            Database::load(&copy).unwrap(),
            Database::load(&path).unwrap()
        );

        let reopened = open(Some(&path), true, true).unwrap();
        assert_eq!(reopened.next_id(), 1);
        assert!(
            open(Some(&path), false, true).unwrap().is_empty(),
            "no_load_db"
        );

        std::fs::write(&path, "[general]\nname memory\n").unwrap();
        assert!(open(Some(&path), true, false).is_err());
        assert!(
            open(Some(&path), false, true).is_err(),
            "it would be saved over"
        );
        assert!(
            open(Some(&path), false, false).unwrap().is_empty(),
            "never touched"
        );
        assert!(call(&mut m, "save").contains("refusing"));
    }
}
