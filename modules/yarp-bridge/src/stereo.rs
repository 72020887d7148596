//! Stereo frames from a live robot: the two camera ports and the head and torso encoders
//! imported together and paired by their envelope stamps, as `data-player` pairs a
//! recording, into the [`Stereo`] frames `sfm` reads.

use std::collections::VecDeque;
use std::time::Instant;

use iolite_data_player::pairing::{PairingOptions, match_stereo};
use iolite_ports::{Envelope, ImageInfo, Stereo, StereoHeader, now_stamp};
use iolite_yarp::{Content, InputPort, WireImage};
use serde::{Deserialize, Serialize};

use crate::convert::number;
use crate::links::{LinkEnv, LinkHandle, RETRY};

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
}

/// One source's YARP input port and the port it imports.
struct Source {
    role: &'static str,
    input: InputPort,
    from: String,
}

/// Runs the stereo link until the bridge stops.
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
    let mut names = vec![
        ("left", settings.left.clone()),
        ("right", settings.right.clone()),
    ];
    names.extend(settings.head.clone().map(|h| ("head", h)));
    names.extend(settings.torso.clone().map(|t| ("torso", t)));
    let mut sources = Vec::new();
    for (role, from) in names {
        let own = format!("{}/stereo/{role}", env.module);
        let Some(input) = link
            .retry(|| InputPort::open(&env.ns, &own, env.version, 4).map_err(|e| e.to_string()))
        else {
            return;
        };
        sources.push(Source { role, input, from });
    }
    let options = PairingOptions {
        max_pair_dt: settings.max_pair_dt,
        max_encoder_dt: settings.max_encoder_dt,
    };
    let mut lefts: History<(Envelope, WireImage)> = History::new();
    let mut rights: History<WireImage> = History::new();
    let mut heads: History<[f64; 6]> = History::new();
    let mut torsos: History<[f64; 3]> = History::new();
    let mut checked = Instant::now() - RETRY;
    while !link.stopping() {
        if checked.elapsed() >= RETRY {
            checked = Instant::now();
            let mut all = true;
            for s in &sources {
                all &= reconnect(s, &link);
            }
            if all {
                link.connected();
            }
        }
        let mut got = false;
        for (i, s) in sources.iter().enumerate() {
            let timeout = if i == 0 {
                std::time::Duration::from_millis(20)
            } else {
                std::time::Duration::ZERO
            };
            while let Some(d) = s.input.receive(timeout) {
                got = true;
                let envelope = d.envelope.unwrap_or(Envelope {
                    seq: 0,
                    stamp: now_stamp(),
                });
                match (i, d.content) {
                    (0, Content::Image(im)) => lefts.push(envelope.stamp, (envelope, im)),
                    (1, Content::Image(im)) => rights.push(envelope.stamp, im),
                    (_, Content::Bottle(items)) => {
                        let v: Vec<f64> = items.iter().filter_map(number).collect();
                        let is_head = s.role == "head";
                        if is_head && v.len() >= 6 {
                            heads.push(envelope.stamp, std::array::from_fn(|k| v[k]));
                        } else if !is_head && v.len() >= 3 {
                            torsos.push(envelope.stamp, std::array::from_fn(|k| v[k]));
                        } else {
                            log::warn!("{}: {} numbers is too few; ignored", s.from, v.len());
                        }
                    }
                    (_, Content::Image(_)) => {
                        log::warn!("{}: an image where encoders were expected; ignored", s.from)
                    }
                }
                if i == 0 {
                    break;
                }
            }
        }
        if got {
            pair(
                &mut lefts, &rights, &heads, &torsos, &settings, options, &publisher, &link,
            );
        }
    }
}

fn reconnect(s: &Source, link: &LinkHandle) -> bool {
    if let Err(e) = s.input.ensure_registered() {
        link.problem(format!("name server: {e}"));
        return false;
    }
    if s.input.senders().contains(&s.from) {
        return true;
    }
    if let Err(e) = s.input.connect_from(&s.from) {
        link.problem(format!("cannot connect from {}: {e}", s.from));
        return false;
    }
    true
}

#[allow(clippy::too_many_arguments)]
fn pair(
    lefts: &mut History<(Envelope, WireImage)>,
    rights: &History<WireImage>,
    heads: &History<[f64; 6]>,
    torsos: &History<[f64; 3]>,
    settings: &StereoImport,
    options: PairingOptions,
    publisher: &iolite_ports::Publisher<Stereo>,
    link: &LinkHandle,
) {
    let right_stamps: Vec<f64> = rights.stamps.iter().copied().collect();
    let head_stamps: Vec<f64> = heads.stamps.iter().copied().collect();
    let torso_stamps: Vec<f64> = torsos.stamps.iter().copied().collect();
    let newest_right = right_stamps.last().copied().unwrap_or(f64::NEG_INFINITY);
    while let Some(&t) = lefts.stamps.front() {
        let m = match_stereo(
            t,
            &right_stamps,
            settings.head.as_ref().map(|_| head_stamps.as_slice()),
            settings.torso.as_ref().map(|_| torso_stamps.as_slice()),
            options,
        );
        let Ok(m) = m else {
            // A later right frame may still pair this left one; give up once rights are past it.
            if newest_right > t + options.max_pair_dt {
                let _ = lefts.stamps.pop_front();
                let _ = lefts.items.pop_front();
                continue;
            }
            return;
        };
        let _ = lefts.stamps.pop_front();
        let Some((envelope, left)) = lefts.items.pop_front() else {
            return;
        };
        let right = &rights.items[m.right];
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
            head: m.head.map_or([0.0; 6], |i| heads.items[i]),
            torso: m.torso.map_or([0.0; 3], |i| torsos.items[i]),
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
            Err(e) => link.problem(format!("{}: {e}", settings.port)),
        }
    }
}
