//! The `data-recorder` module: iolite ports written to a yarpdataplayer folder.

use std::path::PathBuf;
use std::time::Duration;

use iolite_ports::{
    Blobs, Bottle, BottleText, Cloud, Context, Flow, Image, ImageInfo, Joints, Message,
    MessageKind, Module, ModuleError, PixelFormat, PortRole, Received, Reply, Stereo, Subscriber,
    Value, blobs_bottle,
};
use iolite_recording::{Frame, ImageFileFormat, PartKind, PartWriter, RecordingWriter};
use serde::{Deserialize, Deserializer, Serialize};

/// The recorder's settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RecorderSettings {
    /// The folder to create; it must not exist (nothing recorded is ever overwritten).
    pub dir: Option<PathBuf>,
    /// The ports to record: `--port /a` (repeat the key or give a list `["/a", "/b"]`).
    #[serde(deserialize_with = "one_or_many", alias = "port")]
    pub ports: Vec<String>,
    /// Image file format: `ppm` (colour PPM / mono PGM, as yarpdatadumper) or `png`.
    pub image_format: String,
}

impl Default for RecorderSettings {
    fn default() -> Self {
        Self {
            dir: None,
            ports: Vec::new(),
            image_format: "ppm".into(),
        }
    }
}

fn one_or_many<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<String>, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OneOrMany {
        One(String),
        Many(Vec<String>),
    }
    Ok(match OneOrMany::deserialize(d)? {
        OneOrMany::One(s) => vec![s],
        OneOrMany::Many(v) => v,
    })
}

/// Errors of the recorder.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RecorderError {
    /// A setting is missing or wrong.
    #[error("invalid setting: {0}")]
    Setting(String),
    /// Writing the recording failed.
    #[error(transparent)]
    Write(#[from] iolite_recording::WriteError),
    /// A port failed.
    #[error(transparent)]
    Port(#[from] iolite_ports::PortError),
    /// The port carries data the folder format cannot hold.
    #[error("port {port}: {kind} messages cannot be recorded")]
    Unsupported {
        /// The port.
        port: String,
        /// Its message kind.
        kind: &'static str,
    },
}

/// A reader of one recorded port, whatever its kind.
enum Input {
    Image(Subscriber<Image>),
    Joints(Subscriber<Joints>),
    Bottle(Subscriber<BottleText>),
    Blobs(Subscriber<Blobs>),
    Cloud(Subscriber<Cloud>),
    Stereo(Subscriber<Stereo>),
}

/// Where a port is written: one part, or for a stereo port the four parts `data-player`
/// pairs back into stereo frames (`left`, `right`, `head`, `torso` under the port's folder).
enum Sink {
    One(PartWriter),
    Stereo(Box<[PartWriter; 4]>),
}

impl Sink {
    fn messages_written(&self) -> u64 {
        match self {
            Self::One(w) => w.messages_written(),
            Self::Stereo(w) => w[0].messages_written(),
        }
    }

    fn dir(&self) -> &std::path::Path {
        match self {
            Self::One(w) => w.dir(),
            Self::Stereo(w) => w[0].dir().parent().unwrap_or(w[0].dir()),
        }
    }

    fn finish(self) -> Result<(), iolite_recording::WriteError> {
        match self {
            Self::One(w) => w.finish(),
            Self::Stereo(w) => {
                let [l, r, h, t] = *w;
                l.finish()?;
                r.finish()?;
                h.finish()?;
                t.finish()
            }
        }
    }
}

/// The ports `data-player` gives the parts of a recorded stereo port (its defaults), so the
/// folder replays as stereo frames unchanged.
const STEREO_PARTS: [(&str, &str); 4] = [
    ("left", "/icub/camcalib/left/out"),
    ("right", "/icub/camcalib/right/out"),
    ("head", "/icub/head/state:o"),
    ("torso", "/icub/torso/state:o"),
];

/// One port being recorded.
struct Track {
    port: String,
    part: String,
    open: Option<(Input, Sink)>,
    last_seq: Option<u64>,
    dropped: u64,
}

/// The recorder module.
pub struct RecorderModule {
    writer: RecordingWriter,
    image_format: ImageFileFormat,
    tracks: Vec<Track>,
}

/// The part (sub-folder) name of a port: `/icub/camcalib/left/out` → `icub_camcalib_left_out`.
pub fn part_name(port: &str) -> String {
    port.trim_start_matches('/')
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Queue depth of the recorder's readers: deep, so a slow disk does not drop frames.
const DEPTH: usize = 16;

impl RecorderModule {
    fn try_open(&mut self, ctx: &Context, i: usize) -> Result<(), RecorderError> {
        let track = &self.tracks[i];
        let Some(info) = ctx.domain().find_port(&track.port)? else {
            return Ok(());
        };
        let port = track.port.as_str();
        let image = PartKind::Image {
            format: self.image_format,
        };
        let one = |kind| -> Result<Sink, RecorderError> {
            Ok(Sink::One(self.writer.create_part(
                &track.part,
                port,
                kind,
            )?))
        };
        let (input, sink) = match info.role {
            PortRole::Stream(MessageKind::Image) => (
                Input::Image(ctx.subscriber::<Image>(port)?.depth(DEPTH).create()?),
                one(image)?,
            ),
            PortRole::Stream(MessageKind::Joints) => (
                Input::Joints(ctx.subscriber::<Joints>(port)?.depth(DEPTH).create()?),
                one(PartKind::Bottle)?,
            ),
            PortRole::Stream(MessageKind::Bottle) => (
                Input::Bottle(ctx.subscriber::<BottleText>(port)?.depth(DEPTH).create()?),
                one(PartKind::Bottle)?,
            ),
            PortRole::Stream(MessageKind::Blobs) => (
                Input::Blobs(ctx.subscriber::<Blobs>(port)?.depth(DEPTH).create()?),
                one(PartKind::Bottle)?,
            ),
            PortRole::Stream(MessageKind::Cloud) => (
                Input::Cloud(ctx.subscriber::<Cloud>(port)?.depth(DEPTH).create()?),
                one(PartKind::Cloud)?,
            ),
            PortRole::Stream(MessageKind::Stereo) => {
                let part = |(name, source): (&str, &str), kind| {
                    self.writer
                        .create_part(&format!("{}/{name}", track.part), source, kind)
                };
                let [left, right, head, torso] = STEREO_PARTS;
                let writers = [
                    part(left, image)?,
                    part(right, image)?,
                    part(head, PartKind::Bottle)?,
                    part(torso, PartKind::Bottle)?,
                ];
                (
                    Input::Stereo(ctx.subscriber::<Stereo>(port)?.depth(DEPTH).create()?),
                    Sink::Stereo(Box::new(writers)),
                )
            }
            PortRole::Rpc => {
                return Err(RecorderError::Unsupported {
                    port: port.into(),
                    kind: "rpc",
                });
            }
            PortRole::ForeignStream(_) => {
                return Err(RecorderError::Unsupported {
                    port: port.into(),
                    kind: "foreign",
                });
            }
        };
        log::info!("recording {port} into {}", sink.dir().display());
        self.tracks[i].open = Some((input, sink));
        Ok(())
    }

    /// Writes every queued message of every open track; returns how many were written.
    fn drain(&mut self) -> Result<usize, RecorderError> {
        let mut written = 0;
        for track in &mut self.tracks {
            written += drain_track(track)?;
        }
        Ok(written)
    }
}

fn drain_track(track: &mut Track) -> Result<usize, RecorderError> {
    let Some((input, sink)) = track.open.as_mut() else {
        return Ok(0);
    };
    let mut n = 0;
    loop {
        let seq = match (&mut *input, &mut *sink) {
            (Input::Stereo(s), Sink::Stereo(w)) => write_stereo(s, w)?,
            (_, Sink::Stereo(_)) | (Input::Stereo(_), _) => None,
            (input, Sink::One(writer)) => match input {
                Input::Image(s) => write_one(s, writer, |m, w, seq, t| {
                    match image_frame(&m.header().info(), m.payload()) {
                        Ok(frame) => Ok(w.write_image(seq, t, &frame)?),
                        Err(why) => {
                            // Not storable: skip it (counted by the log), keep recording the rest.
                            log::error!("{}: message {seq} not recorded: {why}", w.port());
                            Ok(())
                        }
                    }
                })?,
                Input::Joints(s) => write_one(s, writer, |m, w, seq, t| {
                    Ok(w.write_bottle(seq, t, &numbers_text(m.payload()))?)
                })?,
                Input::Bottle(s) => write_one(s, writer, |m, w, seq, t| {
                    let text = String::from_utf8_lossy(m.payload());
                    Ok(w.write_bottle(seq, t, text.trim())?)
                })?,
                Input::Blobs(s) => write_one(s, writer, |m, w, seq, t| {
                    Ok(w.write_bottle(seq, t, &blobs_bottle(m.payload()).to_string())?)
                })?,
                Input::Cloud(s) => write_one(s, writer, |m, w, seq, t| {
                    let points = m
                        .payload()
                        .iter()
                        .map(|p| ([p.x, p.y, p.z], [p.r, p.g, p.b]));
                    Ok(w.write_cloud(seq, t, &cloud_comments(m.header()), points)?)
                })?,
                Input::Stereo(_) => None,
            },
        };
        let Some(seq) = seq else { break };
        if let Some(last) = track.last_seq
            && seq > last + 1
        {
            track.dropped += seq - last - 1;
            log::warn!(
                "{}: {} message(s) lost before seq {seq}",
                track.port,
                seq - last - 1
            );
        }
        track.last_seq = Some(seq);
        n += 1;
    }
    Ok(n)
}

type WriteFn<M> = fn(&Received<M>, &mut PartWriter, i64, f64) -> Result<(), RecorderError>;

/// Writes the next queued message, if any, and returns its sequence number.
fn write_one<M: Message>(
    sub: &Subscriber<M>,
    writer: &mut PartWriter,
    write: WriteFn<M>,
) -> Result<Option<u64>, RecorderError> {
    let Some(m) = sub.try_receive()? else {
        return Ok(None);
    };
    let env = m.envelope();
    write(&m, writer, env.seq as i64, env.stamp)?;
    Ok(Some(env.seq))
}

/// The PLY header comments of a recorded cloud: its camera view (pose and intrinsics), so
/// its points can be projected back into the image they came from.
fn cloud_comments(h: &iolite_ports::CloudHeader) -> Vec<String> {
    if !h.view.is_known() {
        return Vec::new();
    }
    let v = &h.view;
    let numbers: Vec<String> = v
        .rotation
        .iter()
        .chain(&v.translation)
        .chain(&[v.fx, v.fy, v.cx, v.cy])
        .map(f64::to_string)
        .collect();
    vec![format!(
        "iolite camera_view rotation(9) translation(3) fx fy cx cy width height: {} {} {}",
        numbers.join(" "),
        v.width,
        v.height
    )]
}

/// Writes the next queued stereo frame, if any, into its four parts: the images with their
/// own capture stamps, the encoders with theirs, all under the frame's sequence number.
fn write_stereo(
    sub: &Subscriber<Stereo>,
    w: &mut [PartWriter; 4],
) -> Result<Option<u64>, RecorderError> {
    let Some(m) = sub.try_receive()? else {
        return Ok(None);
    };
    let h = *m.header();
    let seq = h.envelope.seq;
    let (left_len, right_len) = (h.left.byte_len(), h.right.byte_len());
    let payload = m.payload();
    if left_len + right_len > payload.len() {
        log::error!(
            "{}: stereo frame {seq} not recorded: its images overrun the payload",
            w[0].port()
        );
        return Ok(Some(seq));
    }
    let frames = [
        image_frame(&h.left, &payload[..left_len]),
        image_frame(&h.right, &payload[left_len..left_len + right_len]),
    ];
    let [left, right] = match frames {
        [Ok(l), Ok(r)] => [l, r],
        [Err(why), _] | [_, Err(why)] => {
            log::error!("{}: stereo frame {seq} not recorded: {why}", w[0].port());
            return Ok(Some(seq));
        }
    };
    let s = seq as i64;
    w[0].write_image(s, h.left.stamp, &left)?;
    w[1].write_image(s, h.right.stamp, &right)?;
    w[2].write_bottle(s, h.head_stamp, &numbers_text(&h.head))?;
    w[3].write_bottle(s, h.torso_stamp, &numbers_text(&h.torso))?;
    Ok(Some(seq))
}

/// A Bottle of numbers (encoders, a joint state) in text form.
fn numbers_text(values: &[f64]) -> String {
    values
        .iter()
        .map(|v| Value::Float(*v))
        .collect::<Bottle>()
        .to_string()
}

/// The frame of an image of geometry `info` stored in `payload` (rows of `row_bytes`).
fn image_frame(info: &ImageInfo, payload: &[u8]) -> Result<Frame, String> {
    let info = *info;
    if !info.is_consistent(payload.len()) {
        return Err(format!("inconsistent image header {info:?}"));
    }
    let format = match info.pixel_format() {
        Some(PixelFormat::Rgb8) => iolite_recording::PixelFormat::Rgb8,
        Some(PixelFormat::Mono8) => iolite_recording::PixelFormat::Mono8,
        _ => return Err("float images cannot be stored as ppm/png".into()),
    };
    let row = info.width as usize * format.channels();
    let data: Vec<u8> = payload
        .chunks(info.row_bytes as usize)
        .take(info.height as usize)
        .flat_map(|r| &r[..row])
        .copied()
        .collect();
    Frame::new(info.width, info.height, format, data).map_err(|e| e.to_string())
}

impl Module for RecorderModule {
    type Settings = RecorderSettings;
    const DEFAULT_NAME: &'static str = "/yarpdatadumper";

    fn configure(_ctx: &Context, settings: RecorderSettings) -> Result<Self, ModuleError> {
        let dir = settings
            .dir
            .ok_or_else(|| RecorderError::Setting("--dir FOLDER is required".into()))?;
        if settings.ports.is_empty() {
            return Err(RecorderError::Setting("no --port to record".into()).into());
        }
        let image_format = match settings.image_format.as_str() {
            "ppm" => ImageFileFormat::Ppm,
            "png" => ImageFileFormat::Png,
            other => {
                return Err(RecorderError::Setting(format!(
                    "image_format {other:?}: use ppm or png"
                ))
                .into());
            }
        };
        let mut tracks: Vec<Track> = Vec::new();
        for port in &settings.ports {
            iolite_ports::PortName::new(port)?;
            let part = part_name(port);
            if tracks.iter().any(|t| t.part == part) {
                return Err(RecorderError::Setting(format!("port {port} is listed twice")).into());
            }
            tracks.push(Track {
                port: port.clone(),
                part,
                open: None,
                last_seq: None,
                dropped: 0,
            });
        }
        let writer = RecordingWriter::create(&dir)?;
        Ok(Self {
            writer,
            image_format,
            tracks,
        })
    }

    fn period(&self) -> Option<Duration> {
        Some(Duration::from_millis(5))
    }

    fn update(&mut self, ctx: &Context) -> Result<Flow, ModuleError> {
        for i in 0..self.tracks.len() {
            if self.tracks[i].open.is_none() {
                self.try_open(ctx, i)?;
            }
        }
        self.drain()?;
        Ok(Flow::Continue)
    }

    fn respond(&mut self, _ctx: &Context, command: &Bottle) -> Reply {
        match command.command().as_deref() {
            Some("status") => {
                let mut b = Bottle::new();
                for t in &self.tracks {
                    let written = t.open.as_ref().map_or(0, |(_, w)| w.messages_written());
                    let state = if t.open.is_some() {
                        "recording"
                    } else {
                        "waiting"
                    };
                    b.push(
                        Bottle::new()
                            .with(t.port.as_str())
                            .with(state)
                            .with(written as i64)
                            .with(t.dropped as i64),
                    );
                }
                Reply::Send(b)
            }
            _ => Reply::Unknown,
        }
    }

    fn help(&self) -> Vec<String> {
        vec!["status".into()]
    }

    fn close(&mut self, _ctx: &Context) -> Result<(), ModuleError> {
        // Take what is still queued, then close every part.
        self.drain()?;
        for track in &mut self.tracks {
            if let Some((_, writer)) = track.open.take() {
                log::info!(
                    "{}: {} messages recorded, {} lost",
                    track.port,
                    writer.messages_written(),
                    track.dropped
                );
                writer.finish()?;
            }
        }
        Ok(())
    }
}
