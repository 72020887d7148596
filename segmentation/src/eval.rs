//! Scoring a segmentation against ground-truth instance labels.
//!
//! Every ground-truth object with at least `min_area` visible pixels is matched to the
//! predicted blob that overlaps it with the highest IoU (intersection over union); its score
//! is that IoU (0 when nothing overlaps). An object is **missed** when its best IoU is under
//! 0.5. A predicted blob **merges** objects when it holds more than half of the pixels of
//! two or more of them; each such blob counts once.

use std::collections::HashMap;

use crate::labels::{LabelImage, SegmentationError};

/// The score of one ground-truth object in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectScore {
    /// Its ground-truth label.
    pub label: u8,
    /// Its visible pixels.
    pub area: u32,
    /// The IoU of the best-matching predicted blob (0 if none overlaps).
    pub iou: f64,
    /// The id of that blob (0 if none).
    pub matched: u8,
}

/// The scores of one frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FrameScore {
    /// One entry per scored ground-truth object, by label.
    pub objects: Vec<ObjectScore>,
    /// Objects whose best IoU is under 0.5.
    pub missed: usize,
    /// Predicted blobs holding most of two or more objects.
    pub merged: usize,
}

/// Scores summed over frames.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Score {
    /// Frames scored.
    pub frames: usize,
    /// Objects scored over all frames.
    pub objects: usize,
    /// Sum of their IoUs.
    pub iou_sum: f64,
    /// Missed objects over all frames.
    pub missed: usize,
    /// Merging blobs over all frames.
    pub merged: usize,
}

impl Score {
    /// Adds one frame.
    pub fn add(&mut self, frame: &FrameScore) {
        self.frames += 1;
        self.objects += frame.objects.len();
        self.iou_sum += frame.objects.iter().map(|o| o.iou).sum::<f64>();
        self.missed += frame.missed;
        self.merged += frame.merged;
    }

    /// Mean IoU over every scored object of every frame (1 when there was none to find).
    pub fn miou(&self) -> f64 {
        if self.objects == 0 {
            1.0
        } else {
            self.iou_sum / self.objects as f64
        }
    }
}

/// Scores `predicted` against `truth` (same size), counting ground-truth objects of at least
/// `min_area` pixels.
///
/// # Errors
/// [`SegmentationError::Size`] when the two images differ in size.
pub fn score_frame(
    predicted: &LabelImage,
    truth: &LabelImage,
    min_area: u32,
) -> Result<FrameScore, SegmentationError> {
    if (predicted.width(), predicted.height()) != (truth.width(), truth.height()) {
        return Err(SegmentationError::Size {
            width: truth.width(),
            height: truth.height(),
            len: predicted.data().len(),
        });
    }
    let mut truth_area = [0u32; 256];
    let mut pred_area = [0u32; 256];
    let mut overlap: HashMap<(u8, u8), u32> = HashMap::new();
    for (&p, &t) in predicted.data().iter().zip(truth.data()) {
        truth_area[t as usize] += 1;
        pred_area[p as usize] += 1;
        if p != 0 && t != 0 {
            *overlap.entry((t, p)).or_default() += 1;
        }
    }
    let mut score = FrameScore::default();
    let mut holders: HashMap<u8, usize> = HashMap::new();
    for label in 1..=255u8 {
        let area = truth_area[label as usize];
        if area == 0 || area < min_area {
            continue;
        }
        let mut best = ObjectScore {
            label,
            area,
            iou: 0.0,
            matched: 0,
        };
        for (&(t, p), &n) in &overlap {
            if t != label {
                continue;
            }
            let union = area + pred_area[p as usize] - n;
            let iou = f64::from(n) / f64::from(union);
            if iou > best.iou {
                best.iou = iou;
                best.matched = p;
            }
            if 2 * n > area {
                *holders.entry(p).or_default() += 1;
            }
        }
        if best.iou < 0.5 {
            score.missed += 1;
        }
        score.objects.push(best);
    }
    score.merged = holders.values().filter(|&&n| n >= 2).count();
    Ok(score)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(w: u32, h: u32, rects: &[(u8, u32, u32, u32, u32)]) -> LabelImage {
        let mut img = LabelImage::new(w, h);
        for &(l, u0, v0, u1, v1) in rects {
            for v in v0..v1 {
                for u in u0..u1 {
                    img.data_mut()[(v * w + u) as usize] = l;
                }
            }
        }
        img
    }

    #[test]
    fn a_perfect_segmentation_scores_one() {
        let t = image(20, 10, &[(1, 0, 0, 5, 5), (2, 10, 0, 15, 5)]);
        let p = image(20, 10, &[(7, 0, 0, 5, 5), (3, 10, 0, 15, 5)]);
        let s = score_frame(&p, &t, 1).unwrap();
        assert_eq!(s.objects.len(), 2);
        assert!(s.objects.iter().all(|o| o.iou == 1.0));
        assert_eq!((s.missed, s.merged), (0, 0));
    }

    #[test]
    fn a_blob_over_two_objects_merges_them() {
        let t = image(20, 10, &[(1, 0, 0, 5, 5), (2, 5, 0, 10, 5)]);
        let p = image(20, 10, &[(1, 0, 0, 10, 5)]);
        let s = score_frame(&p, &t, 1).unwrap();
        assert_eq!(s.merged, 1);
        assert!(s.objects.iter().all(|o| (o.iou - 0.5).abs() < 1e-12));
        assert_eq!(s.missed, 0, "an IoU of exactly 0.5 is found");
    }

    #[test]
    fn unseen_and_tiny_objects() {
        let t = image(20, 10, &[(1, 0, 0, 5, 5), (2, 10, 0, 11, 1)]);
        let p = LabelImage::new(20, 10);
        let s = score_frame(&p, &t, 2).unwrap();
        assert_eq!(s.objects.len(), 1, "the 1-pixel object is under min_area");
        assert_eq!(s.missed, 1);
        let mut total = Score::default();
        total.add(&s);
        assert_eq!(total.miou(), 0.0);
        assert!(score_frame(&LabelImage::new(3, 3), &t, 1).is_err());
    }
}
