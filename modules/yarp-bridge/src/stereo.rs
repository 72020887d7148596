//! Stereo frames from a live robot: the two camera ports and the head and torso encoders
//! imported together and paired by their envelope stamps, as `data-player` pairs a
//! recording, into the [`Stereo`] frames `sfm` reads.

use std::collections::VecDeque;
use std::time::Instant;

use iolite_data_player::pairing::{PairingOptions, match_stereo};
use iolite_ports::{Envelope, ImageInfo, Publisher, Stereo, StereoHeader, now_stamp};
use iolite_yarp::{Content, Delivery, InputPort, WireImage};
use serde::{Deserialize, Serialize};

use crate::convert::numbers;
use iolite_ports::link::{LinkHandle, RETRY};

use crate::links::{LinkEnv, POLL, keep_receiving, report};

/// Which YARP ports make the stereo frames, and where they go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StereoImport {
    /// Left camera (`/icub/camcalib/left/out`, or `/icub/cam/left` unrectified).
    pub left: String,
    /// Right camera.
    pub right: String,
    /// Head encoders (`/icub/head/state:o`, 6 degrees); `None` for zeros.
    pub head: Option<String>,
    /// Torso encoders (`/icub/torso/state:o`, 3 degrees); `None` for zeros.
    pub torso: Option<String>,
    /// The iolite port of the stereo frames (`sfm`'s `stereo` setting).
    pub port: String,
    /// Largest |left stamp - right stamp|, seconds.
    pub max_pair_dt: f64,
    /// Largest age of an encoder reading at the left image's time, seconds.
    pub max_encoder_dt: f64,
}

impl Default for StereoImport {
    fn default() -> Self {
        Self {
            left: "/icub/camcalib/left/out".into(),
            right: "/icub/camcalib/right/out".into(),
            head: Some("/icub/head/state:o".into()),
            torso: Some("/icub/torso/state:o".into()),
            port: "/yarpdataplayer/stereo:o".into(),
            max_pair_dt: 0.02,
            max_encoder_dt: 0.1,
        }
    }
}

/// How many recent messages of each source are kept for pairing.
const HISTORY: usize = 8;

/// How many messages may wait in the link's one inbox (four sources, encoders at 100 Hz).
const INBOX: usize = 32;

/// Recent messages of one source, oldest first.
struct History<T> {
    stamps: VecDeque<f64>,
    items: VecDeque<T>,
}

impl<T> History<T> {
    fn new() -> Self {
        Self {
            stamps: VecDeque::new(),
            items: VecDeque::new(),
        }
    }

    fn push(&mut self, stamp: f64, item: T) {
        if self.stamps.len() == HISTORY {
            let _ = self.stamps.pop_front();
            let _ = self.items.pop_front();
        }
        self.stamps.push_back(stamp);
        self.items.push_back(item);
    }

    fn pop_front(&mut self) -> Option<T> {
        let _ = self.stamps.pop_front();
        self.items.pop_front()
    }
}

/// The recent messages of the four sources and how they pair.
struct Pairing {
    settings: StereoImport,
    options: PairingOptions,
    lefts: History<(Envelope, WireImage)>,
    rights: History<WireImage>,
    heads: History<[f64; 6]>,
    torsos: History<[f64; 3]>,
}

impl Pairing {
    fn new(settings: StereoImport) -> Self {
        Self {
            options: PairingOptions {
                max_pair_dt: settings.max_pair_dt,
                max_encoder_dt: settings.max_encoder_dt,
            },
            settings,
            lefts: History::new(),
            rights: History::new(),
            heads: History::new(),
            torsos: History::new(),
        }
    }

    /// The YARP ports the link receives from.
    fn sources(&self) -> Vec<&str> {
        let s = &self.settings;
        [
            Some(&s.left),
            Some(&s.right),
            s.head.as_ref(),
            s.torso.as_ref(),
        ]
        .into_iter()
        .flatten()
        .map(String::as_str)
        .collect()
    }

    /// Files one message by the port it came from.
    fn take(&mut self, d: Delivery) {
        let envelope = d.envelope.unwrap_or(Envelope {
            seq: 0,
            stamp: now_stamp(),
        });
        let s = &self.settings;
        let from = d.sender.as_str();
        match d.content {
            Content::Image(im) if from == s.left => self.lefts.push(envelope.stamp, (envelope, im)),
            Content::Image(im) if from == s.right => self.rights.push(envelope.stamp, im),
            Content::Bottle(items)
                if s.head.as_deref() == Some(from) || s.torso.as_deref() == Some(from) =>
            {
                let v = numbers(&items).unwrap_or_default();
                if s.head.as_deref() == Some(from) && v.len() >= 6 {
                    self.heads
                        .push(envelope.stamp, std::array::from_fn(|k| v[k]));
                } else if s.torso.as_deref() == Some(from) && v.len() >= 3 {
                    self.torsos
                        .push(envelope.stamp, std::array::from_fn(|k| v[k]));
                } else {
                    log::warn!("{from}: {} numbers is too few; ignored", v.len());
                }
            }
            _ => log::warn!("{from}: a message of another kind than expected; ignored"),
        }
    }

    /// Publishes every left image that has its right image (and encoders) by now; drops
    /// those that cannot have one any more.
    fn publish(&mut self, publisher: &Publisher<Stereo>, link: &LinkHandle) {
        let right_stamps: Vec<f64> = self.rights.stamps.iter().copied().collect();
        let head_stamps: Vec<f64> = self.heads.stamps.iter().copied().collect();
        let torso_stamps: Vec<f64> = self.torsos.stamps.iter().copied().collect();
        let newest_right = right_stamps.last().copied().unwrap_or(f64::NEG_INFINITY);
        while let Some(&t) = self.lefts.stamps.front() {
            let m = match_stereo(
                t,
                &right_stamps,
                self.settings.head.as_ref().map(|_| head_stamps.as_slice()),
                self.settings
                    .torso
                    .as_ref()
                    .map(|_| torso_stamps.as_slice()),
                self.options,
            );
            let Ok(m) = m else {
                // A later right frame may still pair this left one; give up once rights are
                // past it.
                if newest_right > t + self.options.max_pair_dt {
                    let _ = self.lefts.pop_front();
                    continue;
                }
                return;
            };
            let Some((envelope, left)) = self.lefts.pop_front() else {
                return;
            };
            let right = &self.rights.items[m.right];
            if (right.width, right.height, right.format) != (left.width, left.height, left.format) {
                link.problem("the left and right images differ in size or format");
                continue;
            }
            let header = StereoHeader {
                envelope,
                left: ImageInfo::packed(left.width, left.height, left.format, t),
                right: ImageInfo::packed(
                    right.width,
                    right.height,
                    right.format,
                    right_stamps[m.right],
                ),
                head: m.head.map_or([0.0; 6], |i| self.heads.items[i]),
                torso: m.torso.map_or([0.0; 3], |i| self.torsos.items[i]),
                head_stamp: m.head.map_or(t, |i| head_stamps[i]),
                torso_stamp: m.torso.map_or(t, |i| torso_stamps[i]),
            };
            let sent = publisher
                .loan(left.pixels.len() + right.pixels.len())
                .and_then(|mut loan| {
                    *loan.header_mut() = header;
                    loan.set_envelope(envelope);
                    let p = loan.payload_mut();
                    p[..left.pixels.len()].copy_from_slice(&left.pixels);
                    p[left.pixels.len()..].copy_from_slice(&right.pixels);
                    loan.send()
                });
            match sent {
                Ok(_) => link.passed(),
                Err(e) => link.problem(format!("{}: {e}", self.settings.port)),
            }
        }
    }
}

/// Runs the stereo link until the bridge stops: one YARP input port (`<bridge>/stereo:i`)
/// receives from the cameras and the encoders, each message filed by its sender.
pub fn run(env: LinkEnv, settings: StereoImport, link: LinkHandle) {
    let Some(ctx) = link.retry(|| crate::links::context(&env, "stereo")) else {
        return;
    };
    let Some(publisher) = link.retry(|| {
        ctx.open_publisher::<Stereo>(&settings.port)
            .map_err(|e| e.to_string())
    }) else {
        return;
    };
    let own = format!("{}/stereo:i", env.module);
    let Some(input) = link
        .retry(|| InputPort::open(&env.ns, &own, env.version, INBOX).map_err(|e| e.to_string()))
    else {
        return;
    };
    let mut pairing = Pairing::new(settings);
    let mut checked = Instant::now() - RETRY;
    while !link.stopping() {
        if checked.elapsed() >= RETRY {
            checked = Instant::now();
            report(&link, keep_receiving(&input, &pairing.sources()));
        }
        if let Some(d) = input.receive(POLL) {
            pairing.take(d);
            pairing.publish(&publisher, &link);
        }
    }
}
