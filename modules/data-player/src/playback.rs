//! The replay clock and cursors: which recorded messages are due, with no ports involved.
//!
//! As yarpdataplayer does, a virtual clock starts at the smallest first stamp of all parts
//! and every part sends each message whose stamp is at or before the virtual time.

use std::time::{Duration, Instant};

use iolite_recording::Recording;

/// Playing, paused or stopped, as `getStatus` reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// The clock runs.
    Playing,
    /// The clock is frozen at the current position.
    Paused,
    /// The clock is at the start and frozen.
    Stopped,
}

impl Status {
    /// The word `getStatus` replies.
    pub fn word(self) -> &'static str {
        match self {
            Self::Playing => "playing",
            Self::Paused => "paused",
            Self::Stopped => "stopped",
        }
    }
}

/// One message that is due: part index and entry index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Due {
    /// Index of the part in the recording.
    pub part: usize,
    /// Index of the entry in that part.
    pub entry: usize,
}

/// The replay position of a whole recording.
#[derive(Debug)]
pub struct Playback {
    stamps: Vec<Vec<f64>>,
    cursors: Vec<usize>,
    start: f64,
    end: f64,
    /// Recorded time at `anchor_wall` (the clock reads `anchor_time + elapsed * speed`).
    anchor_time: f64,
    anchor_wall: Instant,
    speed: f64,
    looping: bool,
    status: Status,
    reference: usize,
}

impl Playback {
    /// A stopped playback of `recording`. `reference` is the part whose frames `step`,
    /// `setFrame` and `getFrame` count (usually the left camera).
    pub fn new(recording: &Recording, reference: usize, speed: f64, looping: bool) -> Self {
        let stamps: Vec<Vec<f64>> = recording.parts.iter().map(|p| p.stamps()).collect();
        let (start, end) = recording.time_range().unwrap_or((0.0, 0.0));
        Self {
            cursors: vec![0; stamps.len()],
            stamps,
            start,
            end,
            anchor_time: start,
            anchor_wall: Instant::now(),
            speed,
            looping,
            status: Status::Stopped,
            reference,
        }
    }

    /// The recorded stamps of part `part` (empty for an unknown part), computed once at load.
    pub fn stamps(&self, part: usize) -> &[f64] {
        self.stamps.get(part).map_or(&[], Vec::as_slice)
    }

    /// The status.
    pub fn status(&self) -> Status {
        self.status
    }

    /// The recorded time the clock shows at `now`.
    pub fn clock(&self, now: Instant) -> f64 {
        match self.status {
            Status::Playing => {
                self.anchor_time + now.duration_since(self.anchor_wall).as_secs_f64() * self.speed
            }
            _ => self.anchor_time,
        }
    }

    /// Starts or resumes the clock.
    pub fn play(&mut self, now: Instant) {
        if self.status != Status::Playing {
            self.anchor_wall = now;
            self.status = Status::Playing;
        }
    }

    /// Freezes the clock where it is.
    pub fn pause(&mut self, now: Instant) {
        self.anchor_time = self.clock(now);
        self.status = Status::Paused;
    }

    /// Rewinds to the start and freezes.
    pub fn stop(&mut self) {
        self.rewind();
        self.status = Status::Stopped;
    }

    fn rewind(&mut self) {
        self.cursors.iter_mut().for_each(|c| *c = 0);
        self.anchor_time = self.start;
    }

    /// Messages due at `now` in stamp order, advancing the cursors. When the end is passed
    /// and looping is on, the recording starts over; otherwise the playback stops.
    pub fn due(&mut self, now: Instant) -> Vec<Due> {
        if self.status != Status::Playing {
            return Vec::new();
        }
        let t = self.clock(now);
        let due = self.take_until(t);
        if self.status == Status::Playing && self.finished() {
            if self.looping {
                self.rewind();
                self.anchor_wall = now;
            } else {
                self.status = Status::Stopped;
                self.anchor_time = self.end;
            }
        }
        self.sorted(due)
    }

    fn sorted(&self, mut due: Vec<Due>) -> Vec<Due> {
        due.sort_by(|a, b| {
            self.stamps[a.part][a.entry]
                .total_cmp(&self.stamps[b.part][b.entry])
                .then(a.part.cmp(&b.part))
        });
        due
    }

    fn take_until(&mut self, t: f64) -> Vec<Due> {
        let mut due = Vec::new();
        for (part, stamps) in self.stamps.iter().enumerate() {
            let cursor = &mut self.cursors[part];
            while *cursor < stamps.len() && stamps[*cursor] <= t {
                due.push(Due {
                    part,
                    entry: *cursor,
                });
                *cursor += 1;
            }
        }
        due
    }

    /// Whether every message has been sent.
    pub fn finished(&self) -> bool {
        self.cursors
            .iter()
            .zip(&self.stamps)
            .all(|(c, s)| *c >= s.len())
    }

    /// Sends the next frame of the reference part (and everything recorded up to it), with
    /// the clock paused; at the end it returns nothing.
    pub fn step(&mut self, now: Instant) -> Vec<Due> {
        self.pause(now);
        let Some(&t) = self
            .stamps
            .get(self.reference)
            .and_then(|s| s.get(self.cursors[self.reference]))
        else {
            return Vec::new();
        };
        self.anchor_time = t;
        let due = self.take_until(t);
        self.sorted(due)
    }

    /// Moves every part to frame `n` of the reference part: the next messages sent are those
    /// recorded after that frame's stamp, and frame `n` itself. Returns false when `n` is
    /// out of range.
    pub fn set_frame(&mut self, n: usize) -> bool {
        let Some(&t) = self.stamps.get(self.reference).and_then(|s| s.get(n)) else {
            return false;
        };
        for (cursor, stamps) in self.cursors.iter_mut().zip(&self.stamps) {
            *cursor = stamps.partition_point(|s| *s < t);
        }
        self.anchor_time = t;
        self.anchor_wall = Instant::now();
        if self.status == Status::Stopped {
            self.status = Status::Paused;
        }
        true
    }

    /// The index of the next frame of part `part` (what `getFrame` reports).
    pub fn frame_of(&self, part: usize) -> Option<usize> {
        self.cursors.get(part).copied()
    }

    /// How far the playback is, in percent of the recorded time span.
    pub fn percent(&self, now: Instant) -> f64 {
        let span = self.end - self.start;
        if span <= 0.0 {
            return if self.finished() { 100.0 } else { 0.0 };
        }
        ((self.clock(now) - self.start) / span * 100.0).clamp(0.0, 100.0)
    }

    /// How long until the next message is due, if the clock runs.
    pub fn until_next(&self, now: Instant) -> Option<Duration> {
        if self.status != Status::Playing {
            return None;
        }
        let next = self
            .cursors
            .iter()
            .zip(&self.stamps)
            .filter_map(|(c, s)| s.get(*c))
            .copied()
            .min_by(f64::total_cmp)?;
        let wait = (next - self.clock(now)) / self.speed;
        Some(Duration::from_secs_f64(wait.max(0.0)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use iolite_recording::{PartKind, RecordingWriter};

    fn recording(dir: &std::path::Path) -> Recording {
        let root = dir.join("rec");
        let w = RecordingWriter::create(&root).unwrap();
        let mut a = w.create_part("a", "/a:o", PartKind::Bottle).unwrap();
        let mut b = w.create_part("b", "/b:o", PartKind::Bottle).unwrap();
        for i in 0..5 {
            a.write_bottle(i, 100.0 + i as f64 * 0.1, "1").unwrap();
            b.write_bottle(i, 100.05 + i as f64 * 0.1, "2").unwrap();
        }
        a.finish().unwrap();
        b.finish().unwrap();
        Recording::open(&root).unwrap()
    }

    #[test]
    fn sends_each_message_when_the_clock_passes_its_stamp() {
        let dir = tempfile::tempdir().unwrap();
        let rec = recording(dir.path());
        let mut p = Playback::new(&rec, 0, 2.0, false);
        let t0 = Instant::now();
        assert!(p.due(t0).is_empty(), "stopped: nothing is due");
        p.play(t0);
        assert_eq!(p.due(t0), vec![Due { part: 0, entry: 0 }]);
        // 0.06 s of wall time at speed 2 is 0.12 s of recorded time: up to 100.12.
        let due = p.due(t0 + Duration::from_millis(60));
        assert_eq!(
            due,
            vec![Due { part: 1, entry: 0 }, Due { part: 0, entry: 1 }]
        );
        let rest = p.due(t0 + Duration::from_secs(10));
        assert_eq!(rest.len(), 7);
        assert_eq!(p.status(), Status::Stopped, "no loop: stops at the end");
    }

    #[test]
    fn loops_pauses_steps_and_seeks() {
        let dir = tempfile::tempdir().unwrap();
        let rec = recording(dir.path());
        let mut p = Playback::new(&rec, 0, 1.0, true);
        let t0 = Instant::now();
        p.play(t0);
        assert_eq!(p.due(t0 + Duration::from_secs(1)).len(), 10);
        assert_eq!(p.status(), Status::Playing, "looping restarts");
        assert_eq!(p.frame_of(0), Some(0));

        let mut p = Playback::new(&rec, 0, 1.0, false);
        assert_eq!(p.step(t0), vec![Due { part: 0, entry: 0 }]);
        assert_eq!(
            p.step(t0),
            vec![Due { part: 1, entry: 0 }, Due { part: 0, entry: 1 }]
        );
        assert_eq!(p.status(), Status::Paused);
        assert!(p.set_frame(3));
        assert_eq!(p.frame_of(0), Some(3));
        assert_eq!(p.frame_of(1), Some(3));
        assert!(!p.set_frame(5));
        p.play(t0);
        let due = p.due(t0);
        assert_eq!(due, vec![Due { part: 0, entry: 3 }]);
    }
}
