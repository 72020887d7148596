//! The solver's RPC words, in iKinCartesianSolver's wire form.
//!
//! | request | reply |
//! |---|---|
//! | `[ask] ([xd] (x y z ax ay az theta)) [([pose] [full]\|[xyz])] [([q] (q0 ... q9))]` | `[ack] ([x] (x y z ax ay az theta)) ([q] (q0 ... q9))` (q in degrees; the closest pose when out of reach) |
//! | `[ask] (batch ((x y z ax ay az theta) ...)) [([pose] ...)] [([q] (...))]` | `[ack] ((ok pos_err ori_err ([x] (...)) ([q] (...))) ...)`, ok 1 or 0, in request order |
//! | `[get] [dof]` / `[set] [dof] (d0 ... d9)` | `[ack] (d0 ... d9)` (1 free, 0 blocked, 2 unchanged when setting) |
//! | `[get] [lim] i` / `[set] [lim] i min max` | `[ack] min max` (degrees) |
//! | `[get] [tol]` / `[set] [tol] m` | `[ack] m` (position tolerance, metres) |
//! | `[get] [pose]` / `[set] [pose] [full]\|[xyz]` | `[ack] [full]\|[xyz]` |
//! | `[get] rest_pos` / `[set] rest_pos (..)`, `rest_weights` likewise | `[ack] (...)` |
//!
//! A malformed request gets `[nack] "reason"`.

use iolite_ports::{Bottle, Value};

use crate::solver::PoseMode;

/// A parsed request.
#[derive(Debug, Clone, PartialEq)]
pub enum SolverCommand {
    /// One pose.
    Ask {
        /// The target.
        xd: [f64; 7],
        /// `pose` group, if given.
        mode: Option<PoseMode>,
        /// Start joints, degrees, if given.
        q: Option<Vec<f64>>,
    },
    /// Many poses.
    AskBatch {
        /// The targets.
        xds: Vec<[f64; 7]>,
        /// `pose` group, if given.
        mode: Option<PoseMode>,
        /// Start joints, degrees, if given.
        q: Option<Vec<f64>>,
    },
    /// `get <key> [arg]`.
    Get(String, Option<i64>),
    /// `set <key> <values...>`.
    Set(String, Vec<Value>),
}

fn numbers(b: &Bottle) -> Option<Vec<f64>> {
    b.iter()
        .map(|v| v.as_float().filter(|x| x.is_finite()))
        .collect()
}

fn seven(b: &Bottle) -> Result<[f64; 7], String> {
    let n = numbers(b).ok_or_else(|| format!("({b}) must hold finite numbers"))?;
    n.try_into()
        .map_err(|_| format!("a pose is 7 numbers (x y z ax ay az theta), got ({b})"))
}

fn mode_of(v: Option<&Value>) -> Result<PoseMode, String> {
    match v.and_then(Value::as_word).as_deref() {
        Some("full") => Ok(PoseMode::Full),
        Some("xyz") => Ok(PoseMode::Xyz),
        other => Err(format!("pose is full or xyz, not {other:?}")),
    }
}

/// Parses a request; `Ok(None)` for words that are not the solver's.
///
/// # Errors
/// The reason for the `[nack]`.
pub fn parse(cmd: &Bottle) -> Result<Option<SolverCommand>, String> {
    let word = |i: usize| cmd.get(i).and_then(Value::as_word).map(|w| w.into_owned());
    match word(0).as_deref() {
        Some("ask") => parse_ask(cmd).map(Some),
        Some("get") => {
            let key = word(1).ok_or("get what?")?;
            Ok(Some(SolverCommand::Get(
                key,
                cmd.get(2).and_then(Value::as_int),
            )))
        }
        Some("set") => {
            let key = word(1).ok_or("set what?")?;
            Ok(Some(SolverCommand::Set(
                key,
                cmd.iter().skip(2).cloned().collect(),
            )))
        }
        _ => Ok(None),
    }
}

fn parse_ask(cmd: &Bottle) -> Result<SolverCommand, String> {
    let (mut xd, mut batch, mut mode, mut q) = (None, None, None, None);
    for group in cmd.iter().skip(1) {
        let g = group
            .as_list()
            .ok_or_else(|| format!("ask takes groups like ([xd] (...)), not {group}"))?;
        let key = g
            .get(0)
            .and_then(Value::as_word)
            .ok_or("a group must start with a word")?;
        let arg = g.get(1);
        match key.as_ref() {
            "xd" => {
                xd = Some(seven(
                    arg.and_then(Value::as_list)
                        .ok_or("([xd] (x y z ax ay az theta))")?,
                )?)
            }
            "batch" => {
                let list = arg
                    .and_then(Value::as_list)
                    .ok_or("(batch ((pose) (pose) ...))")?;
                let poses: Result<Vec<[f64; 7]>, String> = list
                    .iter()
                    .map(|p| {
                        p.as_list()
                            .ok_or_else(|| "each batch pose is a list".to_owned())
                            .and_then(seven)
                    })
                    .collect();
                batch = Some(poses?);
            }
            "pose" => mode = Some(mode_of(arg)?),
            "q" => {
                let l = arg.and_then(Value::as_list).ok_or("([q] (q0 ... qn))")?;
                q = Some(numbers(l).ok_or("q must hold finite numbers")?);
            }
            other => return Err(format!("unknown ask group {other:?}")),
        }
    }
    match (xd, batch) {
        (Some(xd), None) => Ok(SolverCommand::Ask { xd, mode, q }),
        (None, Some(xds)) => Ok(SolverCommand::AskBatch { xds, mode, q }),
        (Some(_), Some(_)) => Err("give either xd or batch, not both".into()),
        (None, None) => Err("ask needs ([xd] (x y z ax ay az theta))".into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(text: &str) -> Result<Option<SolverCommand>, String> {
        parse(&Bottle::parse(text).unwrap())
    }

    #[test]
    fn parses_ikin_ask() {
        let c = p("[ask] ([xd] (-0.3 0.1 0.1 0.0 0.0 1.0 3.14)) ([pose] [full]) ([q] (0 0 0 0 0 0 0 0 0 0))").unwrap();
        match c {
            Some(SolverCommand::Ask { xd, mode, q }) => {
                assert_eq!(xd[0], -0.3);
                assert_eq!(mode, Some(PoseMode::Full));
                assert_eq!(q.unwrap().len(), 10);
            }
            other => panic!("{other:?}"),
        }
        let b = p("ask (batch ((-0.3 0.1 0.1 0 0 1 3.14) (-0.3 0.2 0.1 0 0 1 3.14))) (pose xyz)")
            .unwrap();
        assert!(
            matches!(b, Some(SolverCommand::AskBatch { ref xds, mode: Some(PoseMode::Xyz), .. }) if xds.len() == 2)
        );
        assert_eq!(
            p("get dof").unwrap(),
            Some(SolverCommand::Get("dof".into(), None))
        );
        assert_eq!(p("hello").unwrap(), None);
    }

    #[test]
    fn malformed_asks_say_why() {
        assert!(p("ask").unwrap_err().contains("needs"));
        assert!(p("ask ([xd] (1 2 3))").unwrap_err().contains("7 numbers"));
        assert!(
            p("ask ([xd] (nan 0 0 0 0 1 0))")
                .unwrap_err()
                .contains("finite")
        );
        assert!(
            p("ask (pose sideways) ([xd] (0 0 0 0 0 1 0))")
                .unwrap_err()
                .contains("full or xyz")
        );
        assert!(p("ask xd").unwrap_err().contains("groups"));
    }
}
