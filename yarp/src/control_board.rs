//! A robot part's remote control board, over the vocab RPC that YARP 3's
//! `controlBoard_nws_yarp` serves on `<part>/rpc:i` (`get axes`, `get encs`, `get llim j`,
//! `set icmd cmod j pos`, `set vels (..)`, `set poss (..)`).

use iolite_ports::{Bottle, Value, Vocab};

use crate::{NameServer, RpcClient, YarpError, YarpVersion};

/// What a move must respect, checked before anything is sent.
#[derive(Debug, Clone, PartialEq)]
pub struct MoveLimits {
    /// Lowest position of each joint, degrees (the model's limits; the board's own limits
    /// are checked as well).
    pub min_deg: Vec<f64>,
    /// Highest position of each joint, degrees.
    pub max_deg: Vec<f64>,
    /// Fastest reference speed allowed, degrees per second.
    pub max_speed_deg_s: f64,
}

/// A move that passed [`ControlBoard::check_move`], for the board that checked it.
#[derive(Debug, Clone, PartialEq)]
pub struct CheckedMove {
    part: String,
    target_deg: Vec<f64>,
    speed_deg_s: f64,
}

/// A client of one part's control board (`/icub/right_arm`).
#[derive(Debug)]
pub struct ControlBoard {
    part: String,
    rpc: RpcClient,
    axes: usize,
}

fn word(w: &str) -> Value {
    Vocab::new(w).map_or_else(|_| Value::String(w.to_owned()), Value::Vocab)
}

fn command(words: &[&str]) -> Bottle {
    words
        .iter()
        .map(|w| word(w))
        .fold(Bottle::new(), Bottle::with)
}

fn is_ok(reply: &Bottle) -> bool {
    let first = reply.get(0).and_then(Value::as_word);
    matches!(first.as_deref(), Some("ok"))
        || (matches!(first.as_deref(), Some("is")) && reply.iter().any(|v| v.is_word("ok")))
}

impl ControlBoard {
    /// Connects to the board of `part` (its RPC port is `<part>/rpc:i`) and reads its number
    /// of axes.
    ///
    /// # Errors
    /// [`YarpError::UnknownPort`] when the part is not on the network;
    /// [`YarpError::Refused`] when the board does not answer `get axes`.
    pub fn open(
        ns: &NameServer,
        part: &str,
        from: &str,
        version: YarpVersion,
    ) -> Result<Self, YarpError> {
        let mut rpc = RpcClient::new(ns, &format!("{part}/rpc:i"), from, version);
        let reply = rpc.call(&command(&["get", "axes"]))?;
        let axes = reply
            .iter()
            .skip_while(|v| !v.is_word("axes"))
            .nth(1)
            .and_then(Value::as_int)
            .filter(|&n| (1..=64).contains(&n))
            .ok_or_else(|| YarpError::Refused(format!("{part}: `get axes` answered {reply}")))?;
        Ok(Self {
            part: part.to_owned(),
            rpc,
            axes: axes as usize,
        })
    }

    /// The part's name.
    pub fn part(&self) -> &str {
        &self.part
    }

    /// The number of joints.
    pub fn axes(&self) -> usize {
        self.axes
    }

    fn numbers_after(&mut self, request: Bottle, key: &str) -> Result<Vec<f64>, YarpError> {
        let reply = self.rpc.call(&request)?;
        let bad = || YarpError::Refused(format!("{}: `{}` answered {reply}", self.part, request));
        if !is_ok(&reply) {
            return Err(bad());
        }
        let mut after = reply.iter().skip_while(|v| !v.is_word(key)).skip(1);
        let numbers: Vec<f64> = match after.next() {
            Some(Value::List(list)) => list.iter().filter_map(Value::as_float).collect(),
            Some(first) => std::iter::once(first)
                .chain(after)
                .map_while(Value::as_float)
                .collect(),
            None => Vec::new(),
        };
        if numbers.is_empty() {
            return Err(bad());
        }
        Ok(numbers)
    }

    /// The joints' positions, degrees.
    ///
    /// # Errors
    /// As [`ControlBoard::open`].
    pub fn encoders(&mut self) -> Result<Vec<f64>, YarpError> {
        self.numbers_after(command(&["get", "encs"]), "encs")
    }

    /// The board's limits of joint `j`, degrees.
    ///
    /// # Errors
    /// As [`ControlBoard::open`].
    pub fn limits(&mut self, j: usize) -> Result<(f64, f64), YarpError> {
        let n = self.numbers_after(command(&["get", "llim"]).with(Value::Int(j as i64)), "llim")?;
        match n[..] {
            [lo, hi, ..] => Ok((lo, hi)),
            _ => Err(YarpError::Refused(format!(
                "{}: limits of joint {j}: {n:?}",
                self.part
            ))),
        }
    }

    /// Moves the first `target_deg.len()` joints to `target_deg` in position mode at
    /// `speed_deg_s`, after checking every target against `limits` and the board's own
    /// limits and the speed against `limits.max_speed_deg_s`. Nothing is sent when a check
    /// fails.
    ///
    /// # Errors
    /// [`YarpError::Refused`] naming the joint and limit that fail, or what the board
    /// answered.
    pub fn move_to(
        &mut self,
        target_deg: &[f64],
        speed_deg_s: f64,
        limits: &MoveLimits,
    ) -> Result<(), YarpError> {
        let checked = self.check_move(target_deg, speed_deg_s, limits)?;
        self.execute(&checked)
    }

    /// Sends a move [`ControlBoard::check_move`] passed: each joint to position mode at its
    /// speed, then every position at once. Several boards' moves are checked first and
    /// executed after, so a refusal on one sends nothing to any.
    ///
    /// # Errors
    /// [`YarpError::Refused`] for a move checked on another board, or what the board
    /// answered.
    pub fn execute(&mut self, checked: &CheckedMove) -> Result<(), YarpError> {
        if checked.part != self.part {
            return Err(YarpError::Refused(format!(
                "a move checked on {} sent to {}",
                checked.part, self.part
            )));
        }
        let (target_deg, speed_deg_s) = (&checked.target_deg, checked.speed_deg_s);
        let mut current = self.encoders()?;
        current.resize(self.axes, 0.0);
        for j in 0..target_deg.len() {
            self.expect_ok(
                command(&["set", "icmd", "cmod"])
                    .with(Value::Int(j as i64))
                    .with(word("pos")),
            )?;
            self.expect_ok(
                command(&["set", "vel"])
                    .with(Value::Int(j as i64))
                    .with(Value::Float(speed_deg_s)),
            )?;
        }
        current[..target_deg.len()].copy_from_slice(target_deg);
        self.expect_ok(command(&["set", "poss"]).with(Value::floats(&current)))
    }

    /// Runs the checks of [`ControlBoard::move_to`] without moving; the move to
    /// [`ControlBoard::execute`] when they pass.
    ///
    /// # Errors
    /// As [`ControlBoard::move_to`].
    pub fn check_move(
        &mut self,
        target_deg: &[f64],
        speed_deg_s: f64,
        limits: &MoveLimits,
    ) -> Result<CheckedMove, YarpError> {
        let part = self.part.clone();
        let refuse = |why: String| Err(YarpError::Refused(format!("{part}: {why}")));
        if target_deg.is_empty() || target_deg.len() > self.axes {
            return refuse(format!(
                "{} targets for {} joints",
                target_deg.len(),
                self.axes
            ));
        }
        if !(speed_deg_s.is_finite() && speed_deg_s > 0.0) {
            return refuse(format!("speed {speed_deg_s} deg/s is not positive"));
        }
        if speed_deg_s > limits.max_speed_deg_s {
            return refuse(format!(
                "speed {speed_deg_s} deg/s is over the limit of {} deg/s",
                limits.max_speed_deg_s
            ));
        }
        for (j, &q) in target_deg.iter().enumerate() {
            let (Some(&lo), Some(&hi)) = (limits.min_deg.get(j), limits.max_deg.get(j)) else {
                return refuse(format!("no limits given for joint {j}"));
            };
            if !q.is_finite() || q < lo || q > hi {
                return refuse(format!(
                    "joint {j} target {q} deg is outside the model's limits [{lo}, {hi}]"
                ));
            }
            let (blo, bhi) = self.limits(j)?;
            if q < blo || q > bhi {
                return refuse(format!(
                    "joint {j} target {q} deg is outside the board's limits [{blo}, {bhi}]"
                ));
            }
        }
        Ok(CheckedMove {
            part: self.part.clone(),
            target_deg: target_deg.to_vec(),
            speed_deg_s,
        })
    }

    fn expect_ok(&mut self, request: Bottle) -> Result<(), YarpError> {
        let reply = self.rpc.call(&request)?;
        if is_ok(&reply) {
            Ok(())
        } else {
            Err(YarpError::Refused(format!(
                "{}: `{request}` answered {reply}",
                self.part
            )))
        }
    }
}
