//! Label images and blob lists: the output every segmenter produces.

use iolite_ports::Blob;
use serde::{Deserialize, Serialize};

/// The most blobs a label image holds (ids 1 to 255 in 8 bits).
pub const MAX_BLOBS: usize = 255;

/// Errors of segmentation.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SegmentationError {
    /// Image data whose size does not match its width and height.
    #[error("image data of {len} elements for a {width}x{height} image")]
    Size {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Elements given.
        len: usize,
    },
    /// A setting is out of range.
    #[error("invalid setting: {0}")]
    Setting(String),
    /// The input cannot be segmented, for this reason.
    #[error("{0}")]
    Input(String),
    /// An ONNX model could not be read, planned or run: tract's reason (the `onnx` source).
    #[error("onnx model: {0}")]
    Model(String),
    /// An ONNX model's outputs do not fit the configured layout (count, shape, type, NaN or
    /// infinite values), for this reason (the `onnx` source).
    #[error("onnx model output: {0}")]
    ModelOutput(String),
}

/// Checks that `len` elements are `channels` per pixel of a `width` x `height` image.
pub(crate) fn check_size(
    width: u32,
    height: u32,
    channels: usize,
    len: usize,
) -> Result<(), SegmentationError> {
    if len == channels * width as usize * height as usize {
        Ok(())
    } else {
        Err(SegmentationError::Size { width, height, len })
    }
}

/// One blob id a pixel (row-major, 0 = background), the size of the image it labels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LabelImage {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl LabelImage {
    /// An image of background only.
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            data: vec![0; width as usize * height as usize],
        }
    }

    /// Wraps row-major labels.
    ///
    /// # Errors
    /// [`SegmentationError::Size`] if `data` is not `width * height` long.
    pub fn from_raw(width: u32, height: u32, data: Vec<u8>) -> Result<Self, SegmentationError> {
        check_size(width, height, 1, data.len())?;
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width, pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height, pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The labels, row-major.
    pub fn data(&self) -> &[u8] {
        &self.data
    }

    /// The labels, row-major, to write.
    pub fn data_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }

    /// The label at pixel (u, v), `None` outside the image.
    pub fn get(&self, u: u32, v: u32) -> Option<u8> {
        (u < self.width && v < self.height)
            .then(|| self.data[v as usize * self.width as usize + u as usize])
    }

    /// One [`Blob`] for every id present, in increasing id order: its box (inclusive pixel
    /// coordinates) and area.
    pub fn blobs(&self) -> Vec<Blob> {
        let mut stats = [BoxStats::EMPTY; 256];
        let w = self.width as usize;
        for (v, row) in self.data.chunks_exact(w.max(1)).enumerate() {
            for (u, &l) in row.iter().enumerate() {
                if l != 0 {
                    stats[l as usize].add(u as u32, v as u32);
                }
            }
        }
        stats
            .iter()
            .enumerate()
            .filter(|(_, s)| s.area > 0)
            .map(|(id, s)| s.blob(id as u32))
            .collect()
    }

    /// The pixels `(u, v)` of the blob at pixel (u, v), row by row; empty when (u, v) is
    /// background or outside the image (lbpExtract's `get_component_around`).
    pub fn component_around(&self, u: u32, v: u32) -> Vec<(u32, u32)> {
        match self.get(u, v) {
            None | Some(0) => Vec::new(),
            Some(id) => self.pixels_of(id),
        }
    }

    /// The pixels `(u, v)` labelled `id`, row by row.
    pub fn pixels_of(&self, id: u8) -> Vec<(u32, u32)> {
        let w = self.width.max(1) as usize;
        self.data
            .iter()
            .enumerate()
            .filter(|&(_, &l)| l == id && id != 0)
            .map(|(i, _)| ((i % w) as u32, (i / w) as u32))
            .collect()
    }

    /// The pixels labelled `id` as runs `(v, u_start, u_end)` (inclusive), row by row.
    pub fn runs_of(&self, id: u8) -> Vec<(u32, u32, u32)> {
        let mut runs = Vec::new();
        if id == 0 {
            return runs;
        }
        let w = self.width as usize;
        for (v, row) in self.data.chunks_exact(w.max(1)).enumerate() {
            let mut u = 0;
            while u < w {
                if row[u] != id {
                    u += 1;
                    continue;
                }
                let start = u;
                while u < w && row[u] == id {
                    u += 1;
                }
                runs.push((v as u32, start as u32, u as u32 - 1));
            }
        }
        runs
    }
}

/// Running box and area of one region.
#[derive(Debug, Clone, Copy)]
struct BoxStats {
    min_u: u32,
    min_v: u32,
    max_u: u32,
    max_v: u32,
    area: u32,
    sum_v: u64,
}

impl BoxStats {
    const EMPTY: Self = Self {
        min_u: u32::MAX,
        min_v: u32::MAX,
        max_u: 0,
        max_v: 0,
        area: 0,
        sum_v: 0,
    };

    fn add(&mut self, u: u32, v: u32) {
        self.min_u = self.min_u.min(u);
        self.min_v = self.min_v.min(v);
        self.max_u = self.max_u.max(u);
        self.max_v = self.max_v.max(v);
        self.area += 1;
        self.sum_v += u64::from(v);
    }

    fn blob(&self, id: u32) -> Blob {
        Blob {
            tlx: f64::from(self.min_u),
            tly: f64::from(self.min_v),
            brx: f64::from(self.max_u),
            bry: f64::from(self.max_v),
            id,
            area: self.area,
        }
    }

    fn centroid_v(&self) -> f64 {
        self.sum_v as f64 / f64::from(self.area.max(1))
    }
}

/// Which regions become blobs, as lbpExtract filters its contours, and how their boxes are
/// reported. Every segmenter ends with it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BlobFilter {
    /// Smallest blob, pixels (lbpExtract `minArea`, 300 at 320x240).
    pub min_area: u32,
    /// Largest blob, pixels (lbpExtract `maxArea`, 6000 at 320x240).
    pub max_area: u32,
    /// A blob's centroid must lie below this row (lbpExtract `topBound`, 40): the top rows see
    /// the room, not the table.
    pub top_bound: u32,
    /// Pixels added around each reported box (lbpExtract `bbOffset`, 0).
    pub bb_offset: u32,
    /// Reported boxes are clamped to `[border, width - border] x [border, height - border]`
    /// (lbpExtract clamps to 3).
    pub border: u32,
}

impl Default for BlobFilter {
    fn default() -> Self {
        Self {
            min_area: 300,
            max_area: 6000,
            top_bound: 40,
            bb_offset: 0,
            border: 3,
        }
    }
}

impl BlobFilter {
    /// Checks the numbers.
    ///
    /// # Errors
    /// [`SegmentationError::Setting`] naming the bad one.
    pub fn validate(&self) -> Result<(), SegmentationError> {
        if self.min_area > self.max_area {
            return Err(SegmentationError::Setting(format!(
                "min_area {} is above max_area {}",
                self.min_area, self.max_area
            )));
        }
        Ok(())
    }

    /// Turns a region map (any `u32` per pixel, 0 = background; a region is all pixels of one
    /// value) into a label image: regions outside the area window or whose centroid is above
    /// `top_bound` are dropped, at most [`MAX_BLOBS`] are kept (the largest), and the kept
    /// ones are numbered 1, 2, ... from left to right (by box left edge, then top edge).
    ///
    /// # Errors
    /// [`SegmentationError::Size`] if `regions` is not `width * height` long.
    pub fn apply(
        &self,
        width: u32,
        height: u32,
        regions: &[u32],
    ) -> Result<LabelImage, SegmentationError> {
        if regions.len() != width as usize * height as usize {
            return Err(SegmentationError::Size {
                width,
                height,
                len: regions.len(),
            });
        }
        let mut stats: std::collections::HashMap<u32, BoxStats> = Default::default();
        let w = width as usize;
        for (i, &r) in regions.iter().enumerate() {
            if r != 0 {
                stats
                    .entry(r)
                    .or_insert(BoxStats::EMPTY)
                    .add((i % w) as u32, (i / w) as u32);
            }
        }
        let mut kept: Vec<(u32, BoxStats)> = stats
            .into_iter()
            .filter(|(_, s)| {
                (self.min_area..=self.max_area).contains(&s.area)
                    && s.centroid_v() > f64::from(self.top_bound)
            })
            .collect();
        kept.sort_by(|a, b| b.1.area.cmp(&a.1.area).then(a.0.cmp(&b.0)));
        kept.truncate(MAX_BLOBS);
        kept.sort_by_key(|(r, s)| (s.min_u, s.min_v, *r));
        let ids: std::collections::HashMap<u32, u8> = kept
            .iter()
            .enumerate()
            .map(|(i, (r, _))| (*r, i as u8 + 1))
            .collect();
        let data = regions
            .iter()
            .map(|r| ids.get(r).copied().unwrap_or(0))
            .collect();
        Ok(LabelImage {
            width,
            height,
            data,
        })
    }

    /// The blobs of `labels` as published: boxes grown by `bb_offset` and clamped to the
    /// border.
    pub fn report(&self, labels: &LabelImage) -> Vec<Blob> {
        let (w, h) = (f64::from(labels.width()), f64::from(labels.height()));
        let b = f64::from(self.border);
        let off = f64::from(self.bb_offset);
        let clamp = |x: f64, hi: f64| x.max(b.min(hi)).min((hi - b).max(0.0));
        labels
            .blobs()
            .into_iter()
            .map(|blob| Blob {
                tlx: clamp(blob.tlx - off, w),
                tly: clamp(blob.tly - off, h),
                brx: clamp(blob.brx + off, w),
                bry: clamp(blob.bry + off, h),
                ..blob
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn squares() -> (u32, u32, Vec<u32>) {
        let (w, h) = (40u32, 30u32);
        let mut r = vec![0u32; (w * h) as usize];
        for v in 5..15 {
            for u in 20..30 {
                r[(v * w + u) as usize] = 100;
            }
            for u in 2..8 {
                r[(v * w + u) as usize] = 5;
            }
        }
        (w, h, r)
    }

    #[test]
    fn regions_are_numbered_left_to_right_and_filtered_by_area() {
        let (w, h, r) = squares();
        let f = BlobFilter {
            min_area: 10,
            max_area: 200,
            top_bound: 0,
            bb_offset: 0,
            border: 0,
        };
        let labels = f.apply(w, h, &r).unwrap();
        let blobs = labels.blobs();
        assert_eq!(blobs.len(), 2);
        assert_eq!((blobs[0].id, blobs[0].area, blobs[0].tlx), (1, 60, 2.0));
        assert_eq!((blobs[1].id, blobs[1].area, blobs[1].tlx), (2, 100, 20.0));
        let small_only = BlobFilter { max_area: 80, ..f };
        assert_eq!(small_only.apply(w, h, &r).unwrap().blobs().len(), 1);
        let low = BlobFilter { top_bound: 12, ..f };
        assert!(
            low.apply(w, h, &r).unwrap().blobs().is_empty(),
            "centroids at row 9.5"
        );
    }

    #[test]
    fn reported_boxes_grow_by_the_offset_and_stay_inside_the_border() {
        let (w, h, r) = squares();
        let f = BlobFilter {
            min_area: 10,
            max_area: 200,
            top_bound: 0,
            bb_offset: 4,
            border: 3,
        };
        let labels = f.apply(w, h, &r).unwrap();
        let b = f.report(&labels);
        assert_eq!(
            (b[0].tlx, b[0].tly, b[0].brx, b[0].bry),
            (3.0, 3.0, 11.0, 18.0)
        );
        assert_eq!(b[0].area, 60, "the area is the label image's");
    }

    #[test]
    fn components_and_runs_cover_the_blob() {
        let (w, h, r) = squares();
        let f = BlobFilter {
            min_area: 1,
            max_area: 1000,
            top_bound: 0,
            ..BlobFilter::default()
        };
        let labels = f.apply(w, h, &r).unwrap();
        assert_eq!(labels.component_around(25, 10).len(), 100);
        assert!(labels.component_around(0, 0).is_empty());
        assert!(labels.component_around(99, 0).is_empty());
        let runs = labels.runs_of(2);
        assert_eq!(runs.len(), 10);
        assert_eq!(runs[0], (5, 20, 29));
    }

    #[test]
    fn sizes_are_checked() {
        assert!(LabelImage::from_raw(3, 3, vec![0; 8]).is_err());
        assert!(BlobFilter::default().apply(3, 3, &[0; 10]).is_err());
        let bad = BlobFilter {
            min_area: 10,
            max_area: 5,
            ..BlobFilter::default()
        };
        assert!(bad.validate().is_err());
    }
}
