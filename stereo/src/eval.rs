//! Scoring a disparity image against ground truth (the Middlebury way).

use crate::Disparity;

/// Ground-truth disparities of the left view; pixels without ground truth are not scored.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Disparities, row after row; `None` = unknown.
    pub data: Vec<Option<f32>>,
}

impl GroundTruth {
    /// From an 8-bit image storing `disparity * scale`, 0 meaning unknown (Middlebury 2003
    /// `disp2.png`: scale 4).
    pub fn from_scaled(width: usize, height: usize, values: &[u8], scale: f32) -> Self {
        Self {
            width,
            height,
            data: values
                .iter()
                .map(|&v| (v > 0).then(|| f32::from(v) / scale))
                .collect(),
        }
    }
}

/// Error rates over every pixel with ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BadPixelRates {
    /// Pixels with ground truth.
    pub evaluated: usize,
    /// Fraction missing or more than 1 px off.
    pub bad1: f64,
    /// Fraction missing or more than 2 px off.
    pub bad2: f64,
    /// Fraction without a disparity.
    pub invalid: f64,
}

/// Scores `disp` against `gt`: a missing disparity counts as bad.
///
/// # Panics
/// Never; images of different sizes score every pixel as missing.
pub fn evaluate(disp: &Disparity, gt: &GroundTruth) -> BadPixelRates {
    let same = disp.width == gt.width && disp.height == gt.height;
    let (mut n, mut bad1, mut bad2, mut invalid) = (0usize, 0usize, 0usize, 0usize);
    for (i, g) in gt.data.iter().enumerate() {
        let Some(g) = g else { continue };
        n += 1;
        let d = if same { disp.data[i] } else { f32::INFINITY };
        if !d.is_finite() {
            invalid += 1;
            bad1 += 1;
            bad2 += 1;
            continue;
        }
        let e = (d - g).abs();
        bad1 += usize::from(e > 1.0);
        bad2 += usize::from(e > 2.0);
    }
    let f = |k: usize| k as f64 / n.max(1) as f64;
    BadPixelRates {
        evaluated: n,
        bad1: f(bad1),
        bad2: f(bad2),
        invalid: f(invalid),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_counts_as_bad_and_unknown_is_skipped() {
        let gt = GroundTruth::from_scaled(4, 1, &[0, 40, 40, 40], 4.0);
        let disp = Disparity {
            width: 4,
            height: 1,
            data: vec![0.0, 10.5, 11.5, f32::INFINITY],
        };
        let r = evaluate(&disp, &gt);
        assert_eq!(r.evaluated, 3);
        assert!((r.bad1 - 2.0 / 3.0).abs() < 1e-12);
        assert!((r.bad2 - 1.0 / 3.0).abs() < 1e-12);
        assert!((r.invalid - 1.0 / 3.0).abs() < 1e-12);
    }
}
