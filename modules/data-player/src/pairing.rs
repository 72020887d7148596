//! Pairing left and right frames and the encoders by stamp into stereo frames.

use iolite_recording::{latest_at_or_before, nearest};

/// How close in time the parts of a stereo frame must be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairingOptions {
    /// Largest |left stamp - right stamp| in seconds.
    pub max_pair_dt: f64,
    /// Largest age of an encoder reading relative to the left image, in seconds.
    pub max_encoder_dt: f64,
}

/// Why a left frame got no stereo frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unpaired {
    /// No right frame within `max_pair_dt`.
    NoRight,
    /// No encoder reading within `max_encoder_dt` before the image.
    NoEncoders,
}

/// The entries that make up the stereo frame of one left frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StereoMatch {
    /// Right image entry.
    pub right: usize,
    /// Head encoder entry (`None` when the recording has no head part).
    pub head: Option<usize>,
    /// Torso encoder entry (`None` when the recording has no torso part).
    pub torso: Option<usize>,
}

/// Finds the right frame and encoders for a left frame recorded at `t`.
///
/// The right frame is the nearest in time; the encoders are the latest reading at or before
/// the image (what the robot reported when the image was taken), or else the nearest one
/// within the tolerance. `head` and `torso` are `None` when the recording lacks that part.
///
/// # Errors
/// [`Unpaired`] saying which part is missing.
pub fn match_stereo(
    t: f64,
    right: &[f64],
    head: Option<&[f64]>,
    torso: Option<&[f64]>,
    options: PairingOptions,
) -> Result<StereoMatch, Unpaired> {
    let r = nearest(right, t)
        .filter(|&i| (right[i] - t).abs() <= options.max_pair_dt)
        .ok_or(Unpaired::NoRight)?;
    let encoder = |stamps: Option<&[f64]>| -> Result<Option<usize>, Unpaired> {
        let Some(s) = stamps else { return Ok(None) };
        let before = latest_at_or_before(s, t).filter(|&i| t - s[i] <= options.max_encoder_dt);
        let any = || nearest(s, t).filter(|&i| (s[i] - t).abs() <= options.max_encoder_dt);
        before.or_else(any).map(Some).ok_or(Unpaired::NoEncoders)
    };
    Ok(StereoMatch {
        right: r,
        head: encoder(head)?,
        torso: encoder(torso)?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const OPT: PairingOptions = PairingOptions {
        max_pair_dt: 0.01,
        max_encoder_dt: 0.05,
    };

    #[test]
    fn pairs_by_nearest_stamp_and_latest_encoder() {
        let right = [0.002, 0.035, 0.068];
        let head = [0.0, 0.02, 0.04, 0.06];
        let m = match_stereo(0.033, &right, Some(&head), None, OPT).unwrap();
        assert_eq!(
            m,
            StereoMatch {
                right: 1,
                head: Some(1),
                torso: None
            }
        );
    }

    #[test]
    fn refuses_pairs_too_far_apart() {
        assert_eq!(
            match_stereo(0.1, &[0.0, 0.2], None, None, OPT),
            Err(Unpaired::NoRight)
        );
        assert_eq!(
            match_stereo(0.5, &[0.5], Some(&[0.0]), None, OPT),
            Err(Unpaired::NoEncoders)
        );
        assert_eq!(
            match_stereo(0.5, &[], None, None, OPT),
            Err(Unpaired::NoRight)
        );
        // A reading just after the image is accepted when none came before.
        let m = match_stereo(0.5, &[0.5], Some(&[0.51]), Some(&[0.49]), OPT).unwrap();
        assert_eq!((m.head, m.torso), (Some(0), Some(0)));
    }
}
