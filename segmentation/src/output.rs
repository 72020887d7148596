//! The segmentation contract on ports, shared by `lbp-extract` and `mask-segmentation`:
//! `<name>/blobs:o` (the blob list), `<name>/labels:o` (the label image), both with the
//! envelope of the left image, and the RPC words that read the last result
//! (`get_component_around`, `get_blob`, `get_mask`, `get_blobs`) and change settings
//! (`set`/`get`, also lbpExtract's `setMinArea 250` / `getMinArea` form).

use iolite_ports::{
    Blob, Blobs, BlobsHeader, Bottle, Context, Envelope, Image, ImageHeader, ImageInfo,
    PixelFormat, PortError, Publisher, Value, Vocab, blobs_bottle, nack, setting_text,
    with_setting,
};
use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::labels::{BlobFilter, LabelImage};

/// The last published result, kept for the RPC.
#[derive(Debug, Clone)]
struct Last {
    envelope: Envelope,
    labels: LabelImage,
    blobs: Vec<Blob>,
}

/// Counters for `stats`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OutputStats {
    /// Frames segmented and published.
    pub frames: u64,
    /// Frames that could not be segmented (counted, nothing published).
    pub failed: u64,
    /// Time of the last segmentation, seconds.
    pub last_s: f64,
}

/// The contract's two output ports and the last result.
pub struct SegmentationOutput {
    blobs_out: Publisher<Blobs>,
    labels_out: Publisher<Image>,
    last: Option<Last>,
    stats: OutputStats,
}

/// A settings word of the RPC: `set key value`, `get key`, or lbpExtract's `setMinArea v` /
/// `getMinArea`, the key in snake case.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum SettingCommand {
    /// Set `key` to the text `value`.
    Set {
        /// The setting, snake case (`min_area`).
        key: String,
        /// Its new value as text (RON).
        value: String,
    },
    /// Read `key`.
    Get {
        /// The setting, snake case.
        key: String,
    },
}

/// `MinArea` or `bbOffset` as `min_area`, `bb_offset`; snake case stays as it is.
pub fn snake_case(word: &str) -> String {
    let mut out = String::new();
    for (i, c) in word.chars().enumerate() {
        if c.is_ascii_uppercase() {
            if i > 0 && !out.ends_with('_') {
                out.push('_');
            }
            out.push(c.to_ascii_lowercase());
        } else {
            out.push(c);
        }
    }
    out
}

/// Reads a settings word, `None` when `command` is not one.
pub fn parse_setting(command: &Bottle) -> Option<Result<SettingCommand, String>> {
    let word = command.command()?;
    if word.starts_with("get_") {
        return None;
    }
    let arg = |i: usize| {
        command.get(i).map(|v| {
            v.as_word()
                .map_or_else(|| v.to_string(), |w| w.into_owned())
        })
    };
    let (is_set, key, value_at) = match word.as_ref() {
        "set" => (true, arg(1), 2),
        "get" => (false, arg(1), 2),
        w if w.len() > 3 && w.starts_with("set") => (true, Some(w[3..].to_owned()), 1),
        w if w.len() > 3 && w.starts_with("get") => (false, Some(w[3..].to_owned()), 1),
        _ => return None,
    };
    let Some(key) = key else {
        return Some(Err(format!(
            "usage: {word} <setting>{}",
            if is_set { " <value>" } else { "" }
        )));
    };
    let key = snake_case(&key);
    Some(if is_set {
        match arg(value_at) {
            Some(value) => Ok(SettingCommand::Set { key, value }),
            None => Err(format!("usage: set {key} <value>")),
        }
    } else {
        Ok(SettingCommand::Get { key })
    })
}

/// A pixel coordinate from an RPC argument.
fn pixel(command: &Bottle, i: usize) -> Result<u32, String> {
    let v = command
        .get(i)
        .ok_or_else(|| "missing pixel coordinate".to_owned())?;
    let x = v
        .as_float()
        .ok_or_else(|| format!("not a pixel coordinate: {v}"))?;
    if !(x.is_finite() && x >= 0.0 && x < f64::from(u32::MAX)) {
        return Err(format!("pixel coordinate out of range: {x}"));
    }
    Ok(x.round() as u32)
}

impl SegmentationOutput {
    /// Opens `<name>/blobs:o` and `<name>/labels:o`.
    ///
    /// # Errors
    /// A port that cannot be created (e.g. another module already owns it).
    pub fn create(ctx: &Context) -> Result<Self, PortError> {
        Ok(Self {
            blobs_out: ctx
                .publisher::<Blobs>(ctx.port("/blobs:o")?.as_str())?
                .initial_len(64)
                .create()?,
            labels_out: ctx
                .publisher::<Image>(ctx.port("/labels:o")?.as_str())?
                .initial_len(640 * 480)
                .create()?,
            last: None,
            stats: OutputStats::default(),
        })
    }

    /// The counters.
    pub fn stats(&self) -> OutputStats {
        self.stats
    }

    /// Counts a frame that could not be segmented.
    pub fn count_failure(&mut self) {
        self.stats.failed += 1;
    }

    /// Publishes the blob list (boxes reported by `filter`) and the label image of the frame
    /// with `envelope`, taking `seconds` to segment, and keeps them for the RPC. An empty
    /// scene publishes an empty list.
    ///
    /// # Errors
    /// A port failure.
    pub fn publish(
        &mut self,
        envelope: Envelope,
        labels: LabelImage,
        filter: &BlobFilter,
        seconds: f64,
    ) -> Result<(), PortError> {
        let blobs = filter.report(&labels);
        self.blobs_out.publish(
            BlobsHeader {
                envelope,
                width: labels.width(),
                height: labels.height(),
            },
            &blobs,
        )?;
        let info = ImageInfo::packed(
            labels.width(),
            labels.height(),
            PixelFormat::Mono8,
            envelope.stamp,
        );
        self.labels_out
            .publish(ImageHeader::new(envelope, info), labels.data())?;
        self.stats.frames += 1;
        self.stats.last_s = seconds;
        self.last = Some(Last {
            envelope,
            labels,
            blobs,
        });
        Ok(())
    }

    /// Answers the contract's read words from the last result; `None` for other words.
    pub fn answer(&self, command: &Bottle) -> Option<Bottle> {
        let word = command.command()?;
        let result = match word.as_ref() {
            "get_component_around" => self.with_last(|last| {
                let (u, v) = (pixel(command, 1)?, pixel(command, 2)?);
                let mut list = Bottle::new();
                for (x, y) in last.labels.component_around(u, v) {
                    list.push(Value::List(
                        Bottle::new()
                            .with(Value::Int(i64::from(x)))
                            .with(Value::Int(i64::from(y))),
                    ));
                }
                Ok(Bottle::new().with(Value::List(list)))
            }),
            "get_blob" => self.with_last(|last| {
                let (u, v) = (pixel(command, 1)?, pixel(command, 2)?);
                let id = last.labels.get(u, v).unwrap_or(0);
                let blob = last
                    .blobs
                    .iter()
                    .find(|b| id != 0 && b.id == u32::from(id))
                    .ok_or_else(|| format!("no blob at ({u}, {v})"))?;
                Ok(Bottle::new()
                    .with(Value::Int(i64::from(blob.id)))
                    .with(blob.tlx)
                    .with(blob.tly)
                    .with(blob.brx)
                    .with(blob.bry)
                    .with(Value::Int(i64::from(blob.area))))
            }),
            "get_mask" => self.with_last(|last| {
                let id = command
                    .get(1)
                    .and_then(Value::as_int)
                    .filter(|id| (1..=255).contains(id))
                    .ok_or_else(|| "usage: get_mask <id 1..255>".to_owned())?;
                let mut runs = Bottle::new();
                for (v, u0, u1) in last.labels.runs_of(id as u8) {
                    runs.push(Value::List(
                        Bottle::new()
                            .with(Value::Int(i64::from(v)))
                            .with(Value::Int(i64::from(u0)))
                            .with(Value::Int(i64::from(u1))),
                    ));
                }
                Ok(Bottle::new().with(Value::List(runs)))
            }),
            "get_blobs" => self.with_last(|last| Ok(blobs_bottle(&last.blobs))),
            "stats" => {
                let s = self.stats;
                let mut out = Bottle::new();
                let pair = |k: &str, v: Value| {
                    Value::List(Bottle::new().with(Value::String(k.into())).with(v))
                };
                out.push(pair("frames", Value::Int(s.frames as i64)));
                out.push(pair("failed", Value::Int(s.failed as i64)));
                out.push(pair("last_ms", Value::Float(s.last_s * 1e3)));
                out.push(pair(
                    "blobs",
                    Value::Int(self.last.as_ref().map_or(0, |l| l.blobs.len() as i64)),
                ));
                out.push(pair(
                    "seq",
                    Value::Int(self.last.as_ref().map_or(-1, |l| l.envelope.seq as i64)),
                ));
                Ok(out)
            }
            _ => return None,
        };
        Some(result.unwrap_or_else(|reason| nack(&reason)))
    }

    fn with_last(&self, f: impl FnOnce(&Last) -> Result<Bottle, String>) -> Result<Bottle, String> {
        match &self.last {
            Some(last) => f(last),
            None => Err("no frame segmented yet".into()),
        }
    }

    /// The lines `help` lists for the contract's words.
    pub fn help() -> Vec<String> {
        [
            "get_component_around u v: ((u v) ...) the pixels of the blob at (u, v)",
            "get_blob u v: id tlx tly brx bry area of the blob at (u, v)",
            "get_mask id: ((v u_start u_end) ...) the blob's pixels as row runs",
            "get_blobs: ((tlx tly brx bry id) ...) the last blob list",
            "set <setting> <value> | get <setting> (also setMinArea 250 / getMinArea)",
            "reset: the settings the module started with",
            "stats: frames, failed, last_ms, blobs, seq",
        ]
        .map(String::from)
        .to_vec()
    }
}

/// A module under the segmentation contract: what its RPC needs to answer the contract's
/// words, the settings words and `reset` alike in every such module
/// ([`SegmentationModule::respond_segmentation`]).
pub trait SegmentationModule {
    /// The module's settings.
    type Settings: Serialize + DeserializeOwned + Clone;

    /// The contract's ports and last result.
    fn output(&self) -> &SegmentationOutput;

    /// The settings in use.
    fn settings(&self) -> &Self::Settings;

    /// The settings the module started with (`reset`).
    fn initial_settings(&self) -> &Self::Settings;

    /// The full path of a setting the user names (lbp-extract's `min_area` is
    /// `lbp.min_area`); the key itself when it names one already.
    fn setting_path(&self, key: &str) -> String;

    /// Whether the setting at `path` is fixed at start (ports, the mask source).
    fn is_fixed(&self, path: &str) -> bool;

    /// Uses `settings` from the next frame on.
    ///
    /// # Errors
    /// The reason, for settings the module cannot use; the old ones stay.
    fn apply(&mut self, settings: Self::Settings) -> Result<(), String>;

    /// The reply to the contract's read words, `set`/`get` (both forms), `reset` and
    /// `resetAllValues`; `None` for other words.
    fn respond_segmentation(&mut self, command: &Bottle) -> Option<Bottle> {
        if let Some(reply) = self.output().answer(command) {
            return Some(reply);
        }
        if let Some(parsed) = parse_setting(command) {
            return Some(match parsed {
                Err(why) => nack(&why),
                Ok(SettingCommand::Get { key }) => {
                    match setting_text(self.settings(), &self.setting_path(&key)) {
                        Some(text) => Bottle::parse(&text)
                            .unwrap_or_else(|_| Bottle::new().with(Value::String(text))),
                        None => nack(&format!("no setting {key}")),
                    }
                }
                Ok(SettingCommand::Set { key, value }) => {
                    let path = self.setting_path(&key);
                    if self.is_fixed(&path) {
                        return Some(nack(&format!("{key} is fixed at start")));
                    }
                    match with_setting(self.settings(), &path, &value) {
                        Ok(s) => self.apply(s).map_or_else(|why| nack(&why), |()| ok()),
                        Err(e) => nack(&e.to_string()),
                    }
                }
            });
        }
        match command.command().as_deref() {
            Some("reset" | "resetAllValues") => {
                let initial = self.initial_settings().clone();
                Some(self.apply(initial).map_or_else(|why| nack(&why), |()| ok()))
            }
            _ => None,
        }
    }
}

/// The reply to a successful `set`: `[ok]`.
pub fn ok() -> Bottle {
    Bottle::new().with(Value::Vocab(Vocab::OK))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn setting_words_in_both_forms() {
        let parse = |t: &str| parse_setting(&Bottle::parse(t).unwrap());
        assert_eq!(
            parse("setMinArea 250"),
            Some(Ok(SettingCommand::Set {
                key: "min_area".into(),
                value: "250".into()
            }))
        );
        assert_eq!(
            parse("set bb_offset 2"),
            Some(Ok(SettingCommand::Set {
                key: "bb_offset".into(),
                value: "2".into()
            }))
        );
        assert_eq!(
            parse("getbbOffset"),
            Some(Ok(SettingCommand::Get {
                key: "bb_offset".into()
            }))
        );
        assert_eq!(
            parse("get Radius"),
            Some(Ok(SettingCommand::Get {
                key: "radius".into()
            }))
        );
        assert!(matches!(parse("set"), Some(Err(_))));
        assert!(matches!(parse("set min_area"), Some(Err(_))));
        assert_eq!(parse("get_component_around 3 4"), None);
        assert_eq!(parse("stats"), None);
    }

    #[test]
    fn snake_case_of_lbpextract_names() {
        assert_eq!(snake_case("MinArcLength"), "min_arc_length");
        assert_eq!(snake_case("bbOffset"), "bb_offset");
        assert_eq!(snake_case("Radius"), "radius");
        assert_eq!(snake_case("top_bound"), "top_bound");
    }

    #[test]
    fn pixel_arguments_are_checked() {
        let b = Bottle::parse("get_blob 3.4 -1 nan").unwrap();
        assert_eq!(pixel(&b, 1), Ok(3));
        assert!(pixel(&b, 2).is_err());
        assert!(pixel(&b, 3).is_err());
        assert!(pixel(&b, 4).is_err());
    }
}
