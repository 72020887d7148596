//! The `find-superquadric` module.
//!
//! | port | kind | what |
//! |---|---|---|
//! | `<name>/points:rpc` | RPC | a cloud in, its superquadric out (below) |
//! | `cloud` setting (none by default) | [`Cloud`] in | every object cloud published there is fitted |
//! | `<name>/superquadric:o` | [`BottleText`] out | `cx cy cz yaw_deg sx sy sz e1 e2` per fitted cloud, with the cloud's envelope |
//!
//! RPC words, on the one port (the original split them between `points:rpc` and
//! `service:rpc`):
//!
//! | request | reply |
//! |---|---|
//! | `((x y z [r g b [a]]) ...)`, or `points` / `fit` followed by the same (after an optional `(table z)`: this cloud's table height) | `cx cy cz yaw_deg sx sy sz e1 e2` (find-superquadric's 9 numbers), or `[nack] "reason"` |
//! | `fit_file PATH` | the same, for a cloud file (`x y z [r g b [a]]` lines or PLY) |
//! | `set table z` / `set table none` / `get table` | the table height used (none: estimated from each cloud) |
//! | `set remove-outliers (eps minpts)` / `set remove-outliers none` | DBSCAN on or off |
//! | `set random-sample p` / `set inside-penalty w` | the original's service words |
//! | `stats` | `[ack] (residual m) (points_used n) (time_ms t)` of the last fit |

use std::path::Path;
use std::time::Duration;

use iolite_ports::{
    Bottle, BottleHeader, BottleText, Cloud, Context, Flow, Module, ModuleError, PortName,
    Publisher, Reply, Subscriber, Value, Vocab,
};
use iolite_superquadric::{Dbscan, read_cloud_file};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

use crate::find::{FindSettings, Found, find};

/// The module's settings.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FindSuperquadricSettings {
    /// A [`Cloud`] port whose every message (one object's points, root frame) is fitted;
    /// `None` serves RPC only.
    pub cloud: Option<String>,
    /// The table's height (root z, metres); `None` estimates it from each cloud.
    pub table_height: Option<f64>,
    /// Pre-processing and fit.
    pub find: FindSettings,
}

/// The module.
pub struct FindSuperquadricModule {
    settings: FindSuperquadricSettings,
    cloud_in: Option<(PortName, Subscriber<Cloud>)>,
    out: Publisher<BottleText>,
    last: Option<Found>,
}

fn nack(reason: impl Into<String>) -> Reply {
    Reply::Send(
        Bottle::new()
            .with(Value::Vocab(Vocab::NACK))
            .with(Value::String(reason.into())),
    )
}

fn ack(values: impl IntoIterator<Item = Value>) -> Reply {
    Reply::Send(iolite_ports::ack(values))
}

/// The points of a Bottle cloud: lists of 3 to 7 numbers, x y z first.
fn bottle_points(values: &[Value]) -> Result<Vec<Point3<f64>>, String> {
    values
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let l = v
                .as_list()
                .ok_or_else(|| format!("point {i} is not a list (x y z [r g b [a]])"))?;
            let n: Option<Vec<f64>> = l.iter().map(Value::as_float).collect();
            match n.as_deref() {
                Some([x, y, z, ..]) if (3..=7).contains(&l.len()) => Ok(Point3::new(*x, *y, *z)),
                _ => Err(format!("point {i} is not 3 to 7 numbers: ({l})")),
            }
        })
        .collect()
}

fn number(values: &[Value]) -> Option<f64> {
    match values {
        [v] => v.as_float().filter(|x| x.is_finite()),
        _ => None,
    }
}

impl FindSuperquadricModule {
    /// Fits `points`, on the table at `table` (this request's) or the setting's height.
    fn fit(&mut self, points: &[Point3<f64>], table: Option<f64>) -> Result<&Found, String> {
        let table = table.or(self.settings.table_height);
        let found = find(points, table, &self.settings.find).map_err(|e| e.to_string())?;
        log::info!(
            "{} of {} points, residual {:.2} mm, {:.2} ms: {}",
            found.fit.points_used,
            points.len(),
            found.fit.rms_radial_distance * 1e3,
            found.fit.elapsed.as_secs_f64() * 1e3,
            found.fit.superquadric.reply()
        );
        Ok(self.last.insert(found))
    }

    fn reply_fit(&mut self, points: Result<Vec<Point3<f64>>, String>, table: Option<f64>) -> Reply {
        match points.and_then(|p| self.fit(&p, table).map(|f| f.fit.superquadric.reply())) {
            Ok(text) => Reply::Send(Bottle::parse(&text).unwrap_or_default()),
            Err(reason) => nack(reason),
        }
    }

    fn set(&mut self, key: &str, values: &[Value]) -> Result<Reply, String> {
        let s = &mut self.settings;
        match key {
            "table" => {
                s.table_height = match values {
                    [v] if v.as_word().as_deref() == Some("none") => None,
                    _ => Some(number(values).ok_or("set table <z, metres>|none")?),
                };
                Ok(ack([]))
            }
            "remove-outliers" => {
                s.find.preprocess.outliers = match values {
                    [v] if v.as_word().as_deref() == Some("none") => None,
                    [Value::List(l)] => match l.values() {
                        [eps, n] => {
                            let eps = eps.as_float().filter(|e| *e > 0.0);
                            let n = n.as_int().and_then(|n| usize::try_from(n).ok());
                            match (eps, n) {
                                (Some(eps), Some(min_points)) => Some(Dbscan { eps, min_points }),
                                _ => return Err("set remove-outliers (eps > 0 minpts >= 0)".into()),
                            }
                        }
                        _ => return Err("set remove-outliers (eps minpts)|none".into()),
                    },
                    _ => return Err("set remove-outliers (eps minpts)|none".into()),
                };
                Ok(ack([]))
            }
            "random-sample" => {
                let p = number(values)
                    .filter(|p| *p > 0.0 && *p <= 1.0)
                    .ok_or("set random-sample <p in (0, 1]>")?;
                s.find.preprocess.sample_fraction = p;
                Ok(ack([]))
            }
            "inside-penalty" => {
                let w = number(values)
                    .filter(|w| *w > 0.0)
                    .ok_or("set inside-penalty <w > 0>")?;
                s.find.fit.inside_penalty = w;
                Ok(ack([]))
            }
            other => Err(format!(
                "set: unknown key {other:?} (table, remove-outliers, random-sample, inside-penalty)"
            )),
        }
    }

    fn get(&self, key: &str) -> Result<Reply, String> {
        let s = &self.settings;
        Ok(match key {
            "table" => ack([s.table_height.map_or(Value::from("none"), Value::Float)]),
            "remove-outliers" => {
                ack(
                    [s.find.preprocess.outliers.map_or(Value::from("none"), |d| {
                        Value::List(Bottle::new().with(d.eps).with(d.min_points as i64))
                    })],
                )
            }
            "random-sample" => ack([Value::Float(s.find.preprocess.sample_fraction)]),
            "inside-penalty" => ack([Value::Float(s.find.fit.inside_penalty)]),
            other => return Err(format!("get: unknown key {other:?}")),
        })
    }
}

impl Module for FindSuperquadricModule {
    type Settings = FindSuperquadricSettings;
    const DEFAULT_NAME: &'static str = "/find-superquadric";
    const RPC_SUFFIX: &'static str = "/points:rpc";

    fn configure(ctx: &Context, s: FindSuperquadricSettings) -> Result<Self, ModuleError> {
        if s.table_height.is_some_and(|t| !t.is_finite()) {
            return Err("table_height must be a number".into());
        }
        let cloud_in = match &s.cloud {
            Some(name) => Some((PortName::new(name)?, ctx.open_subscriber::<Cloud>(name)?)),
            None => None,
        };
        let out = ctx.open_publisher::<BottleText>(ctx.port("/superquadric:o")?.as_str())?;
        Ok(Self {
            settings: s,
            cloud_in,
            out,
            last: None,
        })
    }

    fn period(&self) -> Option<Duration> {
        self.cloud_in.as_ref().map(|_| Duration::from_millis(200))
    }

    fn wake_on(&self) -> Vec<PortName> {
        self.cloud_in.iter().map(|(n, _)| n.clone()).collect()
    }

    fn update(&mut self, _ctx: &Context) -> Result<Flow, ModuleError> {
        let mut clouds = Vec::new();
        if let Some((_, sub)) = &self.cloud_in {
            while let Some(m) = sub.try_receive()? {
                let points: Vec<Point3<f64>> = m
                    .payload()
                    .iter()
                    .map(|p| Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z)))
                    .collect();
                clouds.push((m.envelope(), points));
            }
        }
        for (envelope, points) in clouds {
            match self.fit(&points, None) {
                Ok(found) => {
                    let text = found.fit.superquadric.reply();
                    self.out
                        .publish(BottleHeader { envelope }, text.as_bytes())?;
                }
                Err(reason) => log::warn!("cloud {}: no superquadric: {reason}", envelope.seq),
            }
        }
        Ok(Flow::Continue)
    }

    fn respond(&mut self, _ctx: &Context, command: &Bottle) -> Reply {
        let values = command.values();
        let word = values.first().and_then(Value::as_word);
        match word.as_deref() {
            Some("points" | "fit") => {
                // An optional `(table z)` first: this cloud's table height.
                let table = values.get(1).and_then(Value::as_list).and_then(|l| {
                    (l.get(0).and_then(Value::as_word).as_deref() == Some("table"))
                        .then(|| l.get(1).and_then(Value::as_float))
                });
                match table {
                    Some(None) => nack("(table z): z must be a number"),
                    Some(Some(z)) if !z.is_finite() => nack("(table z): z must be finite"),
                    Some(Some(z)) => self.reply_fit(bottle_points(&values[2..]), Some(z)),
                    None => self.reply_fit(bottle_points(&values[1..]), None),
                }
            }
            Some("fit_file") => {
                let path = values.get(1).and_then(Value::as_str).map(Path::new);
                let points = path
                    .ok_or_else(|| "fit_file <path>".to_owned())
                    .and_then(|p| read_cloud_file(p).map_err(|e| e.to_string()))
                    .map(|c| c.points);
                self.reply_fit(points, None)
            }
            Some("set") => {
                let key = values
                    .get(1)
                    .and_then(Value::as_word)
                    .map(|k| k.into_owned());
                match key {
                    Some(k) => self.set(&k, &values[2..]).unwrap_or_else(nack),
                    None => nack("set <key> <value>"),
                }
            }
            Some("get") => match values.get(1).and_then(Value::as_word) {
                Some(k) => self.get(&k).unwrap_or_else(nack),
                None => nack("get <key>"),
            },
            Some("stats") => match &self.last {
                Some(f) => ack([
                    Value::List(
                        Bottle::new()
                            .with("residual")
                            .with(f.fit.rms_radial_distance),
                    ),
                    Value::List(
                        Bottle::new()
                            .with("points_used")
                            .with(f.fit.points_used as i64),
                    ),
                    Value::List(
                        Bottle::new()
                            .with("time_ms")
                            .with(f.fit.elapsed.as_secs_f64() * 1e3),
                    ),
                ]),
                None => nack("no fit yet"),
            },
            Some(_) => Reply::Unknown,
            None if !values.is_empty() && values.iter().all(|v| v.as_list().is_some()) => {
                self.reply_fit(bottle_points(values), None)
            }
            None => Reply::Unknown,
        }
    }

    fn help(&self) -> Vec<String> {
        [
            "((x y z [r g b [a]]) ...) or points|fit [(table z)] ((x y z) ...): cx cy cz yaw_deg sx sy sz e1 e2",
            "fit_file PATH",
            "get|set table (z|none)",
            "get|set remove-outliers ((eps minpts)|none)",
            "get|set random-sample p",
            "get|set inside-penalty w",
            "stats",
        ]
        .map(String::from)
        .to_vec()
    }
}
