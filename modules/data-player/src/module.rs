//! The `data-player` module: a recording republished on its recorded ports, plus paired
//! stereo frames, driven by yarpdataplayer's RPC words.

use std::cell::RefCell;
use std::path::{Path, PathBuf};
use std::rc::Rc;
use std::time::{Duration, Instant};

use iolite_ports::{
    Bottle, BottleHeader, BottleText, Context, Envelope, Flow, Image, ImageHeader, ImageInfo,
    Joints, JointsHeader, Module, ModuleError, PixelFormat, PortName, Publisher, Reply, Stereo,
    StereoHeader, Value, Vocab,
};
use iolite_recording::{Frame, Part, PartKind, Recording};
use serde::{Deserialize, Serialize};

use crate::pairing::{PairingOptions, Unpaired, match_stereo};
use crate::playback::{Due, Playback, Status};

/// The player's settings (`--key value` or a RON file with `--from`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlayerSettings {
    /// The recording to load at start (a yarpdataplayer folder); `load` over RPC also works.
    pub dir: Option<PathBuf>,
    /// Replay speed factor (1.0 = recorded timing).
    pub speed: f64,
    /// Start over at the end.
    #[serde(rename = "loop")]
    pub looping: bool,
    /// Start playing as soon as the recording is loaded (else wait for `play`).
    pub autoplay: bool,
    /// Recorded port of the left camera.
    pub left: String,
    /// Recorded port of the right camera.
    pub right: String,
    /// Recorded port of the head encoders.
    pub head: String,
    /// Recorded port of the torso encoders.
    pub torso: String,
    /// Publish paired stereo frames on `<name>/stereo:o`.
    pub stereo: bool,
    /// Largest left/right stamp difference of a stereo pair, seconds.
    pub max_pair_dt: f64,
    /// Largest age of the encoders relative to the left image, seconds.
    pub max_encoder_dt: f64,
    /// Which time column of `data.log` drives replay when a part has two (yarpdatadumper's
    /// `--txTime --rxTime`): 1, the sender's stamp (default), or 2, the time of reception,
    /// as yarpdataplayer's `--withExtraTimeCol`.
    pub time_column: u8,
}

impl Default for PlayerSettings {
    fn default() -> Self {
        Self {
            dir: None,
            speed: 1.0,
            looping: false,
            autoplay: true,
            left: "/icub/camcalib/left/out".into(),
            right: "/icub/camcalib/right/out".into(),
            head: "/icub/head/state:o".into(),
            torso: "/icub/torso/state:o".into(),
            stereo: true,
            max_pair_dt: 0.010,
            max_encoder_dt: 0.050,
            time_column: 1,
        }
    }
}

/// Errors of the player.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PlayerError {
    /// The recording could not be opened.
    #[error(transparent)]
    Open(#[from] iolite_recording::OpenError),
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Setting(String),
    /// A port failed.
    #[error(transparent)]
    Port(#[from] iolite_ports::PortError),
}

/// Where a part is republished.
enum Output {
    Image(Publisher<Image>),
    Joints(Publisher<Joints>, Vec<Vec<f64>>),
    Bottle(Publisher<BottleText>),
    /// A part the player does not replay (point clouds), kept so the others still play.
    Skipped,
}

/// A decoded frame: its entry index and pixels.
type Decoded = (usize, Rc<Frame>);

/// A loaded recording with its ports.
struct Loaded {
    root: PathBuf,
    recording: Recording,
    outputs: Vec<Output>,
    playback: Playback,
    left: Option<usize>,
    right: Option<usize>,
    head: Option<usize>,
    torso: Option<usize>,
    /// The last frame decoded for each part, so a frame that goes out both on its own port
    /// and in a stereo frame is read from disk once.
    decoded: RefCell<Vec<Option<Decoded>>>,
}

/// Counters shown by the `stats` word and in the log at the end.
#[derive(Debug, Default, Clone, Copy)]
struct Stats {
    sent: u64,
    stereo: u64,
    unpaired: u64,
    missing_encoders: u64,
    bad_files: u64,
}

/// The player module.
pub struct PlayerModule {
    settings: PlayerSettings,
    loaded: Option<Loaded>,
    stereo: Option<Publisher<Stereo>>,
    stats: Stats,
}

impl PlayerModule {
    fn load(&mut self, ctx: &Context, dir: &Path) -> Result<(), PlayerError> {
        self.loaded = None; // release the old ports first: the new recording may reuse them
        let mut recording = Recording::open(dir)?;
        if self.settings.time_column == 2 {
            let parts = recording.use_second_time_column();
            log::info!(
                "replaying by the time of reception (second time column) in {parts} part(s)"
            );
        }
        let missing: Vec<String> = recording
            .parts
            .iter()
            .flat_map(|p| (0..p.len()).filter_map(move |i| p.file_path(i)))
            .filter(|f| !f.is_file())
            .map(|f| f.display().to_string())
            .collect();
        if !missing.is_empty() {
            log::error!(
                "{} image file(s) missing, they will be skipped: {}{}",
                missing.len(),
                missing[..missing.len().min(5)].join(", "),
                if missing.len() > 5 { ", ..." } else { "" }
            );
        }
        let mut outputs = Vec::new();
        for part in &recording.parts {
            outputs.push(open_output(ctx, part)?);
        }
        let find = |port: &str| recording.parts.iter().position(|p| p.port() == Some(port));
        let (left, right) = (find(&self.settings.left), find(&self.settings.right));
        let (head, torso) = (find(&self.settings.head), find(&self.settings.torso));
        let reference = left
            .or_else(|| recording.parts.iter().position(|p| p.kind().has_files()))
            .unwrap_or(0);
        let mut playback = Playback::new(
            &recording,
            reference,
            self.settings.speed,
            self.settings.looping,
        );
        if self.settings.autoplay {
            playback.play(Instant::now());
        }
        log::info!(
            "loaded {} ({} parts: {})",
            dir.display(),
            recording.parts.len(),
            recording.names().collect::<Vec<_>>().join(", ")
        );
        if self.settings.stereo && (left.is_none() || right.is_none()) {
            log::warn!(
                "no stereo frames: the recording lacks {} or {}",
                self.settings.left,
                self.settings.right
            );
        }
        let n_parts = recording.parts.len();
        self.loaded = Some(Loaded {
            root: dir.to_owned(),
            recording,
            outputs,
            playback,
            left,
            right,
            head,
            torso,
            decoded: RefCell::new(vec![None; n_parts]),
        });
        Ok(())
    }

    /// Sends everything that is due now.
    fn send_due(&mut self, now: Instant) -> Result<(), PlayerError> {
        let due = match self.loaded.as_mut() {
            Some(loaded) => loaded.playback.due(now),
            None => return Ok(()),
        };
        self.send(&due)
    }

    /// Sends the next frame of the reference part, paused; false at the end.
    fn step(&mut self) -> Result<bool, PlayerError> {
        let due = match self.loaded.as_mut() {
            Some(loaded) => loaded.playback.step(Instant::now()),
            None => return Ok(false),
        };
        self.send(&due)?;
        Ok(!due.is_empty())
    }

    /// Publishes the given entries, and a stereo frame for each left image.
    fn send(&mut self, due: &[Due]) -> Result<(), PlayerError> {
        let Some(loaded) = self.loaded.as_ref() else {
            return Ok(());
        };
        for d in due {
            send_entry(loaded, d.part, d.entry, &mut self.stats)?;
            if Some(d.part) == loaded.left
                && let Some(stereo) = &self.stereo
            {
                send_stereo(loaded, stereo, &self.settings, d.entry, &mut self.stats)?;
            }
        }
        Ok(())
    }
}

fn open_output(ctx: &Context, part: &Part) -> Result<Output, PlayerError> {
    let port = match part.port().map(PortName::new) {
        Some(Ok(p)) => p,
        _ => ctx.port(&format!("/{}:o", part.name))?,
    };
    let name = port.as_str();
    Ok(match part.kind() {
        PartKind::Image { .. } => {
            // Size the shared memory for the recorded frames, so no loan has to grow it.
            let len = part.load_image(0).map_or(1, |f| f.data.len());
            Output::Image(ctx.publisher::<Image>(name)?.initial_len(len).create()?)
        }
        PartKind::Bottle => match joint_values(part) {
            Some(values) => Output::Joints(ctx.open_publisher::<Joints>(name)?, values),
            None => Output::Bottle(ctx.open_publisher::<BottleText>(name)?),
        },
        PartKind::Cloud => {
            log::warn!(
                "part {} holds point clouds, which are not replayed: open its PLY files \
                 (MeshLab, CloudCompare) or `iolite export-mcap` the folder",
                part.name
            );
            Output::Skipped
        }
        other => {
            return Err(PlayerError::Setting(format!(
                "part {} has type {other}, which the player cannot replay",
                part.name
            )));
        }
    })
}

/// The values of a Bottle part whose every message is a flat list of finite numbers (a YARP
/// `Vector`, e.g. encoders), so it is replayed as a joint state.
fn joint_values(part: &Part) -> Option<Vec<Vec<f64>>> {
    part.entries
        .iter()
        .map(|e| {
            let bottle = Bottle::parse(e.bottle()?).ok()?;
            bottle
                .iter()
                .map(|v| v.as_float().filter(|x| x.is_finite()))
                .collect::<Option<Vec<f64>>>()
                .filter(|v| !v.is_empty())
        })
        .collect()
}

/// YARP's replay envelope: the frame index and the recorded time.
fn envelope(part: &Part, entry: usize) -> Envelope {
    Envelope {
        seq: entry as u64,
        stamp: part.entries[entry].stamp,
    }
}

fn image_info(frame: &Frame, stamp: f64) -> ImageInfo {
    let format = match frame.format {
        iolite_recording::PixelFormat::Rgb8 => PixelFormat::Rgb8,
        iolite_recording::PixelFormat::Mono8 => PixelFormat::Mono8,
    };
    ImageInfo::packed(frame.width, frame.height, format, stamp)
}

/// Frame `entry` of part `part`, decoded once however many times it is sent.
fn load_frame(loaded: &Loaded, part: usize, entry: usize, stats: &mut Stats) -> Option<Rc<Frame>> {
    if let Some((e, f)) = &loaded.decoded.borrow()[part]
        && *e == entry
    {
        return Some(Rc::clone(f));
    }
    let p = &loaded.recording.parts[part];
    match p.load_image(entry) {
        Ok(f) => {
            let f = Rc::new(f);
            loaded.decoded.borrow_mut()[part] = Some((entry, Rc::clone(&f)));
            Some(f)
        }
        Err(e) => {
            stats.bad_files += 1;
            log::error!("skipping frame {entry} of {}: {e}", p.name);
            None
        }
    }
}

fn send_entry(
    loaded: &Loaded,
    part: usize,
    entry: usize,
    stats: &mut Stats,
) -> Result<(), PlayerError> {
    let p = &loaded.recording.parts[part];
    let env = envelope(p, entry);
    match &loaded.outputs[part] {
        Output::Image(publisher) => {
            let Some(frame) = load_frame(loaded, part, entry, stats) else {
                return Ok(());
            };
            publisher.publish(
                ImageHeader::new(env, image_info(&frame, env.stamp)),
                &frame.data,
            )?;
        }
        Output::Joints(publisher, values) => {
            publisher.publish(JointsHeader { envelope: env }, &values[entry])?;
        }
        Output::Bottle(publisher) => {
            let text = p.entries[entry].bottle().unwrap_or_default();
            publisher.publish(BottleHeader { envelope: env }, text.as_bytes())?;
        }
        Output::Skipped => return Ok(()),
    }
    stats.sent += 1;
    Ok(())
}

fn encoders<const N: usize>(
    loaded: &Loaded,
    part: Option<usize>,
    entry: Option<usize>,
) -> Option<([f64; N], f64)> {
    let (Some(part), Some(entry)) = (part, entry) else {
        return Some(([0.0; N], f64::NAN));
    };
    let Output::Joints(_, values) = &loaded.outputs[part] else {
        return None;
    };
    let v = values.get(entry)?;
    let mut out = [0.0; N];
    if v.len() < N {
        return None;
    }
    out.copy_from_slice(&v[..N]);
    Some((out, loaded.recording.parts[part].entries[entry].stamp))
}

fn send_stereo(
    loaded: &Loaded,
    publisher: &Publisher<Stereo>,
    settings: &PlayerSettings,
    left_entry: usize,
    stats: &mut Stats,
) -> Result<(), PlayerError> {
    let (Some(l), Some(r)) = (loaded.left, loaded.right) else {
        return Ok(());
    };
    let (left, right) = (&loaded.recording.parts[l], &loaded.recording.parts[r]);
    let t = left.entries[left_entry].stamp;
    let options = PairingOptions {
        max_pair_dt: settings.max_pair_dt,
        max_encoder_dt: settings.max_encoder_dt,
    };
    // The stamps were collected once at load: nothing is allocated per frame.
    let stamps = |part: Option<usize>| part.map(|i| loaded.playback.stamps(i));
    let m = match match_stereo(
        t,
        loaded.playback.stamps(r),
        stamps(loaded.head),
        stamps(loaded.torso),
        options,
    ) {
        Ok(m) => m,
        Err(why) => {
            match why {
                Unpaired::NoRight => stats.unpaired += 1,
                Unpaired::NoEncoders => stats.missing_encoders += 1,
            }
            log::debug!("left frame {left_entry} at {t:.6}: no stereo frame ({why:?})");
            return Ok(());
        }
    };
    let (Some(lf), Some(rf)) = (
        load_frame(loaded, l, left_entry, stats),
        load_frame(loaded, r, m.right, stats),
    ) else {
        return Ok(());
    };
    let (Some((head, head_stamp)), Some((torso, torso_stamp))) = (
        encoders::<6>(loaded, loaded.head, m.head),
        encoders::<3>(loaded, loaded.torso, m.torso),
    ) else {
        stats.missing_encoders += 1;
        return Ok(());
    };
    let header = StereoHeader {
        envelope: envelope(left, left_entry),
        left: image_info(&lf, t),
        right: image_info(&rf, right.entries[m.right].stamp),
        head,
        torso,
        head_stamp,
        torso_stamp,
    };
    let mut loan = publisher.loan(lf.data.len() + rf.data.len())?;
    let payload = loan.payload_mut();
    payload[..lf.data.len()].copy_from_slice(&lf.data);
    payload[lf.data.len()..].copy_from_slice(&rf.data);
    *loan.header_mut() = header;
    loan.set_envelope(header.envelope);
    loan.send()?;
    stats.stereo += 1;
    Ok(())
}

fn ok(yes: bool) -> Reply {
    let word = if yes { Vocab::OK } else { Vocab::FAIL };
    Reply::Send(Bottle::new().with(Value::Vocab(word)))
}

/// How long the player sleeps at most between two checks of its clock.
const TICK: Duration = Duration::from_millis(2);

impl Module for PlayerModule {
    type Settings = PlayerSettings;
    const DEFAULT_NAME: &'static str = "/yarpdataplayer";
    const RPC_SUFFIX: &'static str = "/rpc:i";

    fn configure(ctx: &Context, settings: PlayerSettings) -> Result<Self, ModuleError> {
        if !matches!(settings.time_column, 1 | 2) {
            return Err(PlayerError::Setting(format!(
                "time_column is 1 or 2, got {}",
                settings.time_column
            ))
            .into());
        }
        if !(settings.speed.is_finite() && settings.speed > 0.0) {
            return Err(
                PlayerError::Setting(format!("speed must be > 0, got {}", settings.speed)).into(),
            );
        }
        let stereo = if settings.stereo {
            Some(ctx.open_publisher::<Stereo>(ctx.port("/stereo:o")?.as_str())?)
        } else {
            None
        };
        let dir = settings.dir.clone();
        let mut module = Self {
            settings,
            loaded: None,
            stereo,
            stats: Stats::default(),
        };
        if let Some(dir) = dir {
            module.load(ctx, &dir)?;
        }
        Ok(module)
    }

    fn period(&self) -> Option<Duration> {
        Some(TICK)
    }

    fn update(&mut self, _ctx: &Context) -> Result<Flow, ModuleError> {
        let now = Instant::now();
        self.send_due(now)?;
        // Sleep to the next message if it is due before the next tick, so timing is exact.
        if let Some(wait) = self
            .loaded
            .as_ref()
            .and_then(|l| l.playback.until_next(now))
            && wait < TICK
        {
            std::thread::sleep(wait);
            self.send_due(Instant::now())?;
        }
        Ok(Flow::Continue)
    }

    fn respond(&mut self, ctx: &Context, command: &Bottle) -> Reply {
        let now = Instant::now();
        let word = command.command();
        let arg = command.get(1);
        match (word.as_deref(), &mut self.loaded) {
            (Some("load"), _) => match arg.and_then(Value::as_word) {
                Some(path) => {
                    let path = PathBuf::from(path.as_ref());
                    match self.load(ctx, &path) {
                        Ok(()) => ok(true),
                        Err(e) => {
                            log::error!("load {}: {e}", path.display());
                            Reply::Send(iolite_ports::nack(&e.to_string()))
                        }
                    }
                }
                None => ok(false),
            },
            (Some("play"), Some(l)) => {
                l.playback.play(now);
                ok(true)
            }
            (Some("pause"), Some(l)) => {
                l.playback.pause(now);
                ok(true)
            }
            (Some("stop"), Some(l)) => {
                l.playback.stop();
                ok(true)
            }
            (Some("step"), Some(_)) => match self.step() {
                Ok(any) => ok(any),
                Err(e) => Reply::Send(iolite_ports::nack(&e.to_string())),
            },
            (Some("setFrame"), Some(l)) => {
                let n = arg
                    .and_then(Value::as_int)
                    .and_then(|n| usize::try_from(n).ok());
                ok(n.is_some_and(|n| l.playback.set_frame(n)))
            }
            (Some("getFrame"), Some(l)) => {
                let name = arg.and_then(Value::as_word);
                let part = name.and_then(|n| {
                    l.recording
                        .parts
                        .iter()
                        .position(|p| p.name == n.as_ref() || p.port() == Some(n.as_ref()))
                });
                let frame = part
                    .and_then(|p| l.playback.frame_of(p))
                    .map_or(-1, |f| f as i64);
                Reply::Send(Bottle::new().with(frame))
            }
            (Some("getStatus"), l) => {
                let status = l.as_ref().map_or(Status::Stopped, |l| l.playback.status());
                Reply::Send(Bottle::new().with(status.word()))
            }
            (Some("getSliderPercentage"), l) => {
                let pct = l.as_ref().map_or(0.0, |l| l.playback.percent(now));
                Reply::Send(Bottle::new().with(pct.round() as i64))
            }
            (Some("getPath"), l) => {
                let path = l
                    .as_ref()
                    .map(|l| l.root.display().to_string())
                    .unwrap_or_default();
                Reply::Send(Bottle::new().with(path))
            }
            (Some("stats"), _) => {
                let s = self.stats;
                let mut b = Bottle::new();
                for (k, v) in [
                    ("sent", s.sent),
                    ("stereo", s.stereo),
                    ("unpaired", s.unpaired),
                    ("missing_encoders", s.missing_encoders),
                    ("bad_files", s.bad_files),
                ] {
                    b.push(Bottle::new().with(k).with(v as i64));
                }
                Reply::Send(b)
            }
            (Some("quit"), _) => Reply::SendAndStop(Bottle::new().with(Value::Vocab(Vocab::OK))),
            (Some("play" | "pause" | "stop" | "step" | "setFrame" | "getFrame"), None) => {
                Reply::Send(iolite_ports::nack("no recording loaded: use `load <path>`"))
            }
            _ => Reply::Unknown,
        }
    }

    fn help(&self) -> Vec<String> {
        [
            "load <path>",
            "play",
            "pause",
            "stop",
            "step",
            "setFrame <n>",
            "getFrame <part>",
            "getStatus",
            "getSliderPercentage",
            "getPath",
            "stats",
        ]
        .map(String::from)
        .to_vec()
    }

    fn close(&mut self, _ctx: &Context) -> Result<(), ModuleError> {
        let s = self.stats;
        log::info!(
            "sent {} messages and {} stereo frames; {} left frames unpaired, {} without encoders, {} bad files",
            s.sent,
            s.stereo,
            s.unpaired,
            s.missing_encoders,
            s.bad_files
        );
        Ok(())
    }
}
