//! Which parts of a recording are the two cameras and the head and torso encoders, found by
//! their ports and their content as other setups record them (`/icub/cam/left`,
//! `/icub/camcalib/left/out`, `/myRobot/head/state:o`, folders named `left` or `camLeft`), or
//! as the user names them.

use std::fmt;

use crate::data::Payload;
use crate::info::PartKind;
use crate::read::{Part, Recording};

/// One of the four streams the stereo pipeline needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The left camera.
    Left,
    /// The right camera.
    Right,
    /// The head encoders (6 values).
    Head,
    /// The torso encoders (3 values).
    Torso,
}

impl Source {
    /// All four, in order.
    pub const ALL: [Source; 4] = [Source::Left, Source::Right, Source::Head, Source::Torso];

    /// `left`, `right`, `head`, `torso`.
    pub fn word(self) -> &'static str {
        match self {
            Source::Left => "left",
            Source::Right => "right",
            Source::Head => "head",
            Source::Torso => "torso",
        }
    }

    /// The values an encoder message has (`None` for cameras).
    fn encoder_values(self) -> Option<usize> {
        match self {
            Source::Head => Some(6),
            Source::Torso => Some(3),
            _ => None,
        }
    }
}

/// A part taken as one of the [`Source`]s.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Found {
    /// The part's name.
    pub part: String,
    /// The port it replays on.
    pub port: String,
    /// Its messages.
    pub messages: usize,
    /// How it was chosen: `given`, `by its name`, `by its content`.
    pub how: &'static str,
}

/// The four streams of a recording, as found.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Sources {
    /// Left, right, head, torso: the part taken, or why none was.
    pub found: Vec<(Source, Result<Found, String>)>,
}

impl Sources {
    /// The part taken as `source`, if any.
    pub fn get(&self, source: Source) -> Option<&Found> {
        self.found
            .iter()
            .find(|(s, _)| *s == source)
            .and_then(|(_, f)| f.as_ref().ok())
    }

    /// The sources with no part, and why.
    pub fn missing(&self) -> Vec<(Source, &str)> {
        self.found
            .iter()
            .filter_map(|(s, f)| f.as_ref().err().map(|why| (*s, why.as_str())))
            .collect()
    }
}

impl fmt::Display for Sources {
    /// One line per source: `left: part cam_left (/icub/cam/left, 120 messages, by its
    /// name)` or `torso: missing (why)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (source, found) in &self.found {
            match found {
                Ok(p) => writeln!(
                    f,
                    "{:>5}: part {} ({}, {} messages, {})",
                    source.word(),
                    p.part,
                    p.port,
                    p.messages,
                    p.how
                )?,
                Err(why) => writeln!(f, "{:>5}: missing ({why})", source.word())?,
            }
        }
        Ok(())
    }
}

/// The lower-case words of a part's name and port (`/icub/camcalib/left/out` gives `icub`,
/// `camcalib`, `left`, `out`; `camLeft` gives `cam`, `left`).
fn words(part: &Part) -> Vec<String> {
    let mut text = part.name.clone();
    if let Some(port) = part.port() {
        text.push(' ');
        text.push_str(port);
    }
    let mut out = Vec::new();
    let mut word = String::new();
    let mut previous_lower = false;
    for c in text.chars() {
        if !c.is_alphanumeric() {
            previous_lower = false;
            if !word.is_empty() {
                out.push(std::mem::take(&mut word));
            }
            continue;
        }
        // camLeft -> cam, left
        if c.is_uppercase() && previous_lower && !word.is_empty() {
            out.push(std::mem::take(&mut word));
        }
        previous_lower = c.is_lowercase();
        word.extend(c.to_lowercase());
    }
    if !word.is_empty() {
        out.push(word);
    }
    out
}

/// How many numbers the first message of a Bottle part holds (`None` when it holds anything
/// else or the part has no messages).
fn numbers_per_message(part: &Part) -> Option<usize> {
    let Payload::Bottle(text) = &part.entries.first()?.payload else {
        return None;
    };
    let values: Option<Vec<f64>> = text
        .split_whitespace()
        .map(|w| w.trim_matches(['(', ')']).parse().ok())
        .collect();
    values.map(|v| v.len())
}

fn is_camera(part: &Part) -> bool {
    matches!(part.kind(), PartKind::Image { .. })
}

/// Whether `part` can be `source` by its content (an image part for a camera, Bottles of the
/// right count of numbers for encoders).
fn fits(part: &Part, source: Source) -> bool {
    match source.encoder_values() {
        None => is_camera(part),
        Some(n) => part.kind() == PartKind::Bottle && numbers_per_message(part) == Some(n),
    }
}

fn found(part: &Part, how: &'static str) -> Found {
    Found {
        part: part.name.clone(),
        port: part.port().unwrap_or(&part.name).to_owned(),
        messages: part.entries.len(),
        how,
    }
}

impl Recording {
    /// The parts to replay as the cameras and encoders. `given` names some of them (a port or
    /// a part name each, in [`Source::ALL`]'s order); the others are found: first a part that
    /// fits by content and whose name or port has the source's word (`left`, `right`,
    /// `head`, `torso`), then the only part that fits by content and is not taken (encoders:
    /// 6 numbers a message for the head, 3 for the torso).
    pub fn sources(&self, given: [Option<&str>; 4]) -> Sources {
        let mut taken: Vec<&str> = Vec::new();
        let mut out = Vec::new();
        // Given ones first, so that finding never takes a part the user named.
        let mut chosen: Vec<Option<Result<Found, String>>> = vec![None; 4];
        for (i, source) in Source::ALL.into_iter().enumerate() {
            let Some(name) = given[i] else { continue };
            let part = self
                .find_by_port(name)
                .or_else(|| self.part(name))
                .filter(|p| fits(p, source));
            chosen[i] = Some(match part {
                Some(p) => {
                    taken.push(&p.name);
                    Ok(found(p, "given"))
                }
                None => Err(format!(
                    "{name} is no {} part of the recording",
                    if source.encoder_values().is_some() {
                        "encoder"
                    } else {
                        "image"
                    }
                )),
            });
        }
        for (i, source) in Source::ALL.into_iter().enumerate() {
            if chosen[i].is_some() {
                continue;
            }
            let free = |p: &&Part| fits(p, source) && !taken.contains(&p.name.as_str());
            let by_name = self
                .parts
                .iter()
                .filter(free)
                .find(|p| words(p).iter().any(|w| w == source.word()));
            let by_content = || {
                let mut fitting = self.parts.iter().filter(free);
                let only = fitting.next();
                only.filter(|_| fitting.next().is_none() && source.encoder_values().is_some())
            };
            chosen[i] = Some(
                match by_name
                    .map(|p| (p, "by its name"))
                    .or_else(|| by_content().map(|p| (p, "by its content")))
                {
                    Some((p, how)) => {
                        taken.push(&p.name);
                        Ok(found(p, how))
                    }
                    None => Err(match source.encoder_values() {
                        None => {
                            format!("no image part has {:?} in its name or port", source.word())
                        }
                        Some(n) => format!(
                            "no Bottle part of {n} numbers a message has {:?} in its name or port, \
                         and not exactly one other does",
                            source.word()
                        ),
                    }),
                },
            );
        }
        for (source, f) in Source::ALL.into_iter().zip(chosen) {
            out.push((source, f.expect("every source chosen")));
        }
        Sources { found: out }
    }

    /// Makes the second time column (`tx+rx` parts: the time of reception) each entry's
    /// stamp, as yarpdataplayer's `--withExtraTimeCol 2` does; parts with one column keep
    /// theirs. Returns how many parts changed.
    pub fn use_second_time_column(&mut self) -> usize {
        let mut changed = 0;
        for part in &mut self.parts {
            let mut any = false;
            for e in &mut part.entries {
                if let Some(extra) = e.extra_stamp {
                    e.stamp = extra;
                    any = true;
                }
            }
            changed += usize::from(any);
        }
        changed
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ImageFileFormat, RecordingWriter};

    fn recording(parts: &[(&str, &str, PartKind, &str)]) -> (tempfile::TempDir, Recording) {
        let tmp = tempfile::tempdir().unwrap();
        let root = tmp.path().join("rec");
        let w = RecordingWriter::create(&root).unwrap();
        for (name, port, kind, bottle) in parts {
            let mut p = w.create_part(name, port, *kind).unwrap();
            match kind {
                PartKind::Bottle => p.write_bottle(0, 1.0, bottle).unwrap(),
                _ => p
                    .write_image(
                        0,
                        1.0,
                        &crate::Frame::new(2, 2, crate::PixelFormat::Rgb8, vec![0; 12]).unwrap(),
                    )
                    .unwrap(),
            }
            p.finish().unwrap();
        }
        let rec = Recording::open(&root).unwrap();
        (tmp, rec)
    }

    #[test]
    fn cameras_and_encoders_are_found_by_name_and_content() {
        let png = PartKind::Image {
            format: ImageFileFormat::Png,
        };
        let (_tmp, rec) = recording(&[
            ("camLeft", "/robot/cam/0", png, ""),
            ("cam_right", "/robot/cam/1", png, ""),
            (
                "neck",
                "/robot/neck/state:o",
                PartKind::Bottle,
                "1 2 3 4 5 6",
            ),
            ("waist", "/robot/waist/state:o", PartKind::Bottle, "1 2 3"),
        ]);
        let s = rec.sources([None; 4]);
        assert!(s.missing().is_empty(), "{s}");
        assert_eq!(s.get(Source::Left).unwrap().part, "camLeft");
        assert_eq!(s.get(Source::Right).unwrap().port, "/robot/cam/1");
        assert_eq!(s.get(Source::Head).unwrap().how, "by its content");
        assert_eq!(s.get(Source::Torso).unwrap().port, "/robot/waist/state:o");
        // Given by port, and a wrong one said.
        let s = rec.sources([
            Some("/robot/cam/1"),
            Some("/robot/cam/0"),
            Some("waist"),
            None,
        ]);
        assert_eq!(s.get(Source::Left).unwrap().part, "cam_right");
        assert_eq!(s.get(Source::Right).unwrap().how, "given");
        let missing = s.missing();
        assert_eq!(missing.len(), 1, "{s}");
        assert!(missing[0].1.contains("waist is no encoder part"), "{s}");
        assert!(s.to_string().contains("missing"));
    }

    #[test]
    fn the_second_time_column_can_drive_replay() {
        let text = "0 10.0 10.5 1 2 3\r\n1 10.1 10.6 1 2 3\r\n";
        let (_tmp, mut rec) = recording(&[("torso", "/t", PartKind::Bottle, "1 2 3")]);
        let dir = rec.parts[0].dir.clone();
        std::fs::write(dir.join("data.log"), text).unwrap();
        let info = std::fs::read_to_string(dir.join("info.log")).unwrap();
        std::fs::write(
            dir.join("info.log"),
            info.replace("Stamp: tx;", "Stamp: tx+rx;"),
        )
        .unwrap();
        rec = Recording::open(&rec.root).unwrap();
        assert_eq!(rec.parts[0].entries[1].stamp, 10.1);
        assert_eq!(rec.use_second_time_column(), 1);
        assert_eq!(rec.parts[0].entries[1].stamp, 10.6);
    }
}
