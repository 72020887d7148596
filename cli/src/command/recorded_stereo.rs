//! Stereo frames read straight from a recording (no ports), paired as `data-player` pairs
//! them: for offline tools that run the pipeline in one process (`iolite eval-seg`).

use anyhow::{Context as _, bail};
use iolite_data_player::pairing::{PairingOptions, match_stereo};
use iolite_ports::{Bottle, Envelope, ImageInfo, PixelFormat, StereoHeader};
use iolite_recording::{Part, Recording};

/// An encoder part and its values, one list a message.
type Encoders<'a> = Option<(&'a Part, Vec<Vec<f64>>)>;

/// The parts of a recording that make stereo frames.
pub struct RecordedStereo<'a> {
    left: &'a Part,
    right: &'a Part,
    head: Encoders<'a>,
    torso: Encoders<'a>,
    stamps: [Vec<f64>; 4],
    options: PairingOptions,
}

/// The encoder values of a part, one list a message.
fn numbers(part: &Part) -> anyhow::Result<Vec<Vec<f64>>> {
    part.entries
        .iter()
        .enumerate()
        .map(|(i, e)| {
            let text = e
                .bottle()
                .with_context(|| format!("{}: entry {i} is not a Bottle", part.dir.display()))?;
            let bottle = Bottle::parse(text)
                .with_context(|| format!("{}: entry {i}", part.dir.display()))?;
            bottle
                .iter()
                .map(|v| v.as_float().filter(|x| x.is_finite()))
                .collect::<Option<Vec<f64>>>()
                .with_context(|| {
                    format!("{}: entry {i} is not a list of numbers", part.dir.display())
                })
        })
        .collect()
}

impl<'a> RecordedStereo<'a> {
    /// Finds the camera and encoder parts by the ports iCub records them from
    /// (`/icub/camcalib/{left,right}/out`, `/icub/{head,torso}/state:o`), or by the part
    /// names `left`, `right`, `head`, `torso`.
    ///
    /// # Errors
    /// A missing camera part, or encoder parts that are not lists of numbers.
    pub fn new(rec: &'a Recording) -> anyhow::Result<Self> {
        let find = |port: &str, name: &str| rec.find_by_port(port).or_else(|| rec.part(name));
        let left = find("/icub/camcalib/left/out", "left")
            .context("the recording has no left camera part (/icub/camcalib/left/out)")?;
        let right = find("/icub/camcalib/right/out", "right")
            .context("the recording has no right camera part (/icub/camcalib/right/out)")?;
        let encoders = |port: &str, name: &str| -> anyhow::Result<Encoders<'a>> {
            match find(port, name) {
                Some(p) => Ok(Some((p, numbers(p)?))),
                None => Ok(None),
            }
        };
        let head = encoders("/icub/head/state:o", "head")?;
        let torso = encoders("/icub/torso/state:o", "torso")?;
        let stamps = [
            left.stamps(),
            right.stamps(),
            head.as_ref().map(|(p, _)| p.stamps()).unwrap_or_default(),
            torso.as_ref().map(|(p, _)| p.stamps()).unwrap_or_default(),
        ];
        Ok(Self {
            left,
            right,
            head,
            torso,
            stamps,
            options: PairingOptions {
                max_pair_dt: 0.010,
                max_encoder_dt: 0.050,
            },
        })
    }

    /// The number of left images.
    pub fn len(&self) -> usize {
        self.left.len()
    }

    /// The stereo frame of left image `i` (header and payload, as `data-player` sends it),
    /// `None` when it has no partner or encoders.
    ///
    /// # Errors
    /// An image file that cannot be read, or left and right images of another format than
    /// rgb or mono.
    pub fn frame(&self, i: usize) -> anyhow::Result<Option<(StereoHeader, Vec<u8>)>> {
        let t = self.stamps[0][i];
        let has = |k: usize, part: &Encoders<'_>| part.as_ref().map(|_| self.stamps[k].as_slice());
        let Ok(m) = match_stereo(
            t,
            &self.stamps[1],
            has(2, &self.head),
            has(3, &self.torso),
            self.options,
        ) else {
            return Ok(None);
        };
        let lf = self.left.load_image(i)?;
        let rf = self.right.load_image(m.right)?;
        let info = |f: &iolite_recording::Frame, stamp: f64| {
            let format = match f.format {
                iolite_recording::PixelFormat::Rgb8 => PixelFormat::Rgb8,
                iolite_recording::PixelFormat::Mono8 => PixelFormat::Mono8,
            };
            ImageInfo::packed(f.width, f.height, format, stamp)
        };
        let encoders =
            |part: &Option<(&Part, Vec<Vec<f64>>)>, entry: Option<usize>, n: usize| match (
                part, entry,
            ) {
                (Some((p, values)), Some(e)) if values[e].len() >= n => {
                    Ok((values[e][..n].to_vec(), p.entries[e].stamp))
                }
                (Some((p, _)), Some(e)) => {
                    bail!("{}: entry {e} has fewer than {n} values", p.dir.display())
                }
                _ => Ok((vec![0.0; n], f64::NAN)),
            };
        let (head, head_stamp) = encoders(&self.head, m.head, 6)?;
        let (torso, torso_stamp) = encoders(&self.torso, m.torso, 3)?;
        let header = StereoHeader {
            envelope: Envelope {
                seq: i as u64,
                stamp: t,
            },
            left: info(&lf, t),
            right: info(&rf, self.stamps[1][m.right]),
            head: head.try_into().expect("six values"),
            torso: torso.try_into().expect("three values"),
            head_stamp,
            torso_stamp,
        };
        let mut payload = lf.data;
        payload.extend_from_slice(&rf.data);
        Ok(Some((header, payload)))
    }
}
