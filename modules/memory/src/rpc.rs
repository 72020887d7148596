//! OPC's RPC words, as vocabs (`[add]`) or plain words (`add`).
//!
//! | request | reply |
//! |---|---|
//! | `[add] ((p v) ...)` | `[ack] (id N)` |
//! | `[get] ((id N))` | `[ack] ((id N) (p v) ...)` |
//! | `[get] ((id N) (propSet (p ...)))` | `[ack] ((p v) ...)`, those of the named properties the object has |
//! | `[set] ((id N) (p v) ...)` | `[ack]`; properties are added or replaced |
//! | `[del] ((id N))` | `[ack]`; the object is gone, its id is not handed out again |
//! | `[del] ((id N) (propSet (p ...)))` | `[ack]`; those properties are gone |
//! | `[del] (all)` | `[ack]`; every object is gone |
//! | `[ask] ((p op v) && (p op v) \|\| (p op v) ...)` | `[ack] (id (N ...))`, op one of `==` `!=` `<` `<=` `>` `>=`; `&&` binds tighter than `\|\|` |
//! | `[ask] (all)` | `[ack] (id (N ...))`, every id |
//! | `save`, `save PATH` | `[ack]`, once the database is written to its file (or PATH) |
//! | `dump` | `[ack] ((id N) (p v) ...) ...`, every object |
//!
//! `id` is reserved: an `(id N)` among the properties of `add` or `set` is refused. A
//! malformed request, an unknown id or a bad operator gets `[nack] "reason"`.

use iolite_ports::{Bottle, Value};

use crate::database::{ID, Id, Property};
use crate::query::{Condition, Op, Query};

/// A parsed request.
#[derive(Debug, Clone, PartialEq)]
pub enum MemoryCommand {
    /// `add ((p v) ...)`.
    Add(Vec<Property>),
    /// `get ((id N) [(propSet (p ...))])`.
    Get {
        /// The object.
        id: Id,
        /// The properties wanted; `None` for all of them.
        props: Option<Vec<String>>,
    },
    /// `set ((id N) (p v) ...)`.
    Set {
        /// The object.
        id: Id,
        /// The properties to add or replace.
        props: Vec<Property>,
    },
    /// `del ((id N) [(propSet (p ...))])`.
    Del {
        /// The object.
        id: Id,
        /// The properties to remove; `None` to remove the object.
        props: Option<Vec<String>>,
    },
    /// `del (all)`.
    DelAll,
    /// `ask (...)`.
    Ask(Query),
    /// `save [PATH]`.
    Save(Option<String>),
    /// `dump`.
    Dump,
}

/// Parses a request; `Ok(None)` for words that are not the database's (`quit`, `help`, ...).
///
/// # Errors
/// The reason for the `[nack]`.
pub fn parse(cmd: &Bottle) -> Result<Option<MemoryCommand>, String> {
    let Some(word) = cmd.command() else {
        return Ok(None);
    };
    let word = word.into_owned();
    let args = &cmd.values()[1..];
    let command = match word.as_str() {
        "add" => MemoryCommand::Add(properties(the_list(&word, args)?.iter())?),
        "get" => {
            let (id, props) = target(the_list(&word, args)?)?;
            MemoryCommand::Get { id, props }
        }
        "set" => {
            let list = the_list(&word, args)?;
            MemoryCommand::Set {
                id: id_group(list.get(0))?,
                props: properties(list.iter().skip(1))?,
            }
        }
        "del" => match args {
            [v] if is_all(v) => MemoryCommand::DelAll,
            _ => {
                let (id, props) = target(the_list(&word, args)?)?;
                MemoryCommand::Del { id, props }
            }
        },
        "ask" => match args {
            [v] if is_all(v) => MemoryCommand::Ask(Query::All),
            _ => MemoryCommand::Ask(query(the_list(&word, args)?)?),
        },
        "save" => match args {
            [] => MemoryCommand::Save(None),
            [path] => MemoryCommand::Save(Some(
                path.as_word()
                    .ok_or_else(|| format!("save takes a file name, not {path}"))?
                    .into_owned(),
            )),
            _ => return Err("save [file]".into()),
        },
        "dump" if args.is_empty() => MemoryCommand::Dump,
        "dump" => return Err("dump takes no arguments".into()),
        _ => return Ok(None),
    };
    Ok(Some(command))
}

/// The one list argument of `word`.
fn the_list<'a>(word: &str, args: &'a [Value]) -> Result<&'a Bottle, String> {
    match args {
        [Value::List(list)] => Ok(list),
        _ => Err(format!("{word} takes one list: {word} ((...) ...)")),
    }
}

/// Whether `v` is `all` or `(all)`.
fn is_all(v: &Value) -> bool {
    v.is_word("all")
        || v.as_list()
            .is_some_and(|l| l.len() == 1 && l.values()[0].is_word("all"))
}

/// `(id N)`.
fn id_group(v: Option<&Value>) -> Result<Id, String> {
    let group = v.and_then(Value::as_list);
    match group.map(Bottle::values) {
        Some([key, Value::Int(n)]) if key.is_word(ID) => Ok(*n),
        _ => Err(format!(
            "expected (id N) with N a whole number, not {}",
            v.map_or_else(|| "nothing".to_owned(), Value::to_string)
        )),
    }
}

/// `(id N) [(propSet (p ...))]`.
fn target(list: &Bottle) -> Result<(Id, Option<Vec<String>>), String> {
    let id = id_group(list.get(0))?;
    let props = match list.values().get(1..) {
        None | Some([]) => None,
        Some([Value::List(group)]) => match group.values() {
            [key, Value::List(names)] if key.is_word("propSet") => Some(
                names
                    .iter()
                    .map(|n| {
                        n.as_word()
                            .map(|w| w.into_owned())
                            .ok_or_else(|| format!("a property name is a word, not {n}"))
                    })
                    .collect::<Result<_, _>>()?,
            ),
            _ => return Err(format!("expected (propSet (p ...)), not ({group})")),
        },
        Some(_) => return Err("expected (id N) and at most one (propSet (p ...))".into()),
    };
    Ok((id, props))
}

/// `(p v) ...`.
fn properties<'a>(items: impl Iterator<Item = &'a Value>) -> Result<Vec<Property>, String> {
    items
        .map(|item| match item.as_list().map(Bottle::values) {
            Some([name, value]) => name
                .as_word()
                .map(|n| (n.into_owned(), value.clone()))
                .ok_or_else(|| format!("a property name is a word, not {name}")),
            _ => Err(format!("a property is (name value), not {item}")),
        })
        .collect()
}

/// `(p op v) && (p op v) || ...`, `&&` within a group, `||` between groups.
fn query(list: &Bottle) -> Result<Query, String> {
    let mut groups = vec![Vec::new()];
    let mut items = list.iter();
    loop {
        let item = items
            .next()
            .ok_or("ask needs a condition (p op v), after every && and ||")?;
        let group = groups.last_mut().expect("there is always a group");
        group.push(condition(item)?);
        match items.next() {
            None => return Ok(Query::AnyOf(groups)),
            Some(v) if v.is_word("&&") => {}
            Some(v) if v.is_word("||") => groups.push(Vec::new()),
            Some(v) => return Err(format!("expected && or || between conditions, not {v}")),
        }
    }
}

/// `(p op v)`.
fn condition(item: &Value) -> Result<Condition, String> {
    let Some([prop, op, value]) = item.as_list().map(Bottle::values) else {
        return Err(format!("a condition is (p op v), not {item}"));
    };
    let prop = prop
        .as_word()
        .ok_or_else(|| format!("a property name is a word, not {prop}"))?;
    let op = op
        .as_word()
        .and_then(|w| Op::from_word(&w))
        .ok_or_else(|| format!("unknown operator {op}: use == != < <= > >="))?;
    Ok(Condition::new(&prop, op, value.clone()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(text: &str) -> Result<Option<MemoryCommand>, String> {
        parse(&Bottle::parse(text).unwrap())
    }

    fn prop(name: &str, value: impl Into<Value>) -> Property {
        (name.to_owned(), value.into())
    }

    #[test]
    fn parses_opcs_words_as_vocabs_or_words() {
        let add = MemoryCommand::Add(vec![
            prop("name", "octopus"),
            prop("position_3d", Bottle::parse("-0.3 0.1 0.05").unwrap()),
        ]);
        assert_eq!(
            p("[add] ((name octopus) (position_3d (-0.3 0.1 0.05)))").unwrap(),
            Some(add.clone())
        );
        assert_eq!(
            p("add ((name octopus) (position_3d (-0.3 0.1 0.05)))").unwrap(),
            Some(add)
        );
        assert_eq!(p("[add] ()").unwrap(), Some(MemoryCommand::Add(Vec::new())));
        assert_eq!(
            p("[get] ((id 3))").unwrap(),
            Some(MemoryCommand::Get { id: 3, props: None })
        );
        assert_eq!(
            p("get ((id 3) (propSet (name position_3d)))").unwrap(),
            Some(MemoryCommand::Get {
                id: 3,
                props: Some(vec!["name".into(), "position_3d".into()])
            })
        );
        assert_eq!(
            p("[set] ((id 0) (x 1) (y 2.5))").unwrap(),
            Some(MemoryCommand::Set {
                id: 0,
                props: vec![prop("x", 1), prop("y", 2.5)]
            })
        );
        assert_eq!(
            p("[del] ((id 1) (propSet (x)))").unwrap(),
            Some(MemoryCommand::Del {
                id: 1,
                props: Some(vec!["x".into()])
            })
        );
        assert_eq!(
            p("[del] ((id 1))").unwrap(),
            Some(MemoryCommand::Del { id: 1, props: None })
        );
        assert_eq!(p("[del] (all)").unwrap(), Some(MemoryCommand::DelAll));
        assert_eq!(p("del all").unwrap(), Some(MemoryCommand::DelAll));
        assert_eq!(
            p("[ask] (all)").unwrap(),
            Some(MemoryCommand::Ask(Query::All))
        );
        assert_eq!(p("save").unwrap(), Some(MemoryCommand::Save(None)));
        assert_eq!(
            p("save /tmp/m.ron").unwrap(),
            Some(MemoryCommand::Save(Some("/tmp/m.ron".into())))
        );
        assert_eq!(p("[dump]").unwrap(), Some(MemoryCommand::Dump));
        assert_eq!(p("quit").unwrap(), None);
        assert_eq!(p("help").unwrap(), None);
        assert_eq!(p("(1 2)").unwrap(), None);
    }

    #[test]
    fn parses_ask_conditions() {
        let c = |p: &str, op, v: Value| Condition::new(p, op, v);
        assert_eq!(
            p("[ask] ((entity == object) && (size < 0.1) || (name == car))").unwrap(),
            Some(MemoryCommand::Ask(Query::AnyOf(vec![
                vec![
                    c("entity", Op::Eq, "object".into()),
                    c("size", Op::Lt, 0.1.into())
                ],
                vec![c("name", Op::Eq, "car".into())],
            ])))
        );
        assert_eq!(
            p("ask ((x >= 2) || (x <= -2) || (x != 0) && (x > 1))").unwrap(),
            Some(MemoryCommand::Ask(Query::AnyOf(vec![
                vec![c("x", Op::Ge, 2.into())],
                vec![c("x", Op::Le, (-2).into())],
                vec![c("x", Op::Ne, 0.into()), c("x", Op::Gt, 1.into())],
            ])))
        );
    }

    #[test]
    fn malformed_requests_say_why() {
        let why = |text: &str| p(text).unwrap_err();
        assert!(why("add").contains("one list"));
        assert!(why("add (name octopus)").contains("(name value)"));
        assert!(why("add ((name))").contains("(name value)"));
        assert!(why("add ((name a b))").contains("(name value)"));
        assert!(why("add ((3 x))").contains("word"));
        assert!(why("add ((p 1)) ((q 2))").contains("one list"));
        assert!(why("get").contains("one list"));
        assert!(why("get ()").contains("(id N)"));
        assert!(why("get ((id x))").contains("(id N)"));
        assert!(why("get ((id 1.5))").contains("(id N)"));
        assert!(why("get ((name 3))").contains("(id N)"));
        assert!(why("get ((id 1) (props (x)))").contains("propSet"));
        assert!(why("get ((id 1) (propSet x))").contains("propSet"));
        assert!(why("get ((id 1) (propSet (1)))").contains("word"));
        assert!(why("get ((id 1) (propSet (x)) (more))").contains("at most one"));
        assert!(why("set ((x 1))").contains("(id N)"));
        assert!(why("set ((id 0) x)").contains("(name value)"));
        assert!(why("del").contains("one list"));
        assert!(why("del (everything)").contains("(id N)"));
        assert!(why("ask ()").contains("needs a condition"));
        assert!(why("ask ((x == 1) &&)").contains("after every"));
        assert!(why("ask ((x == 1) (y == 2))").contains("&& or ||"));
        assert!(why("ask ((x =~ 1))").contains("unknown operator"));
        assert!(why("ask ((x ==))").contains("(p op v)"));
        assert!(why("ask (x == 1)").contains("(p op v)"));
        assert!(why("save (a b)").contains("file name"));
        assert!(why("save a b").contains("save [file]"));
        assert!(why("dump now").contains("no arguments"));
    }
}
