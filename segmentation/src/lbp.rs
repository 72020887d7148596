//! The `lbp-extract` method: objects on a table found as what differs from the table in
//! texture and colour, then cut out one by one with a graph cut.
//!
//! lbpExtract (robotology/segmentation) thresholds a VAR-LBP texture map, cleans it with
//! morphology, keeps the contours in an area and arc-length window and runs GrabCut inside
//! each one's box. [`LbpSegmenter`] keeps that shape, but learns what the table looks like
//! instead of assuming it has no texture, so that it also finds plain objects on a textured
//! table and objects whose outlines touch:
//!
//! 1. **Texture.** The original 3x3 LBP code ([`LbpSegmenter::lbp_image`], lbpExtract's
//!    `/lbp:o`) and the local variance VAR(`neighbours`, `radius`) of every pixel
//!    ([`LbpSegmenter::variance_map`]).
//! 2. **Appearance.** Every pixel falls into one bin of (chromaticity, which a shadow keeps;
//!    brightness; textured or not, by VAR against [`LbpSettings::texture_threshold`]).
//! 3. **Table model.** The histogram of a band along the image border, cut into stretches:
//!    a colour counts as table (or as the room behind it) only when it is common in several
//!    stretches, so an object cut by the border does not teach the table its colours; every
//!    table bin also lends weight to its darker bins (its shadows). The objects' model is
//!    what the rest of the image holds beyond that; a second pass re-learns both from the
//!    first split.
//! 4. **Candidates.** The log-likelihood ratio of the two, averaged over 5x5 pixels,
//!    thresholded ([`LbpSettings::threshold`]), opened by `min_width` (thin lines of table
//!    texture go) and split into 8-connected components
//!    ([`LbpSegmenter::candidate_mask`], lbpExtract's `/contourslbp:o`).
//! 5. **Graph cut.** Around each candidate's outline, within [`LbpSettings::margin`]
//!    pixels, a GrabCut: the candidate's own colour model against the table's (learnt in
//!    its box and in the whole image), re-learnt from pixel-by-pixel decisions for up to
//!    `num_iteration - 1` rounds until they settle, then an exact minimum cut
//!    (Boykov–Kolmogorov) with a contrast-sensitive smoothness term
//!    ([`LbpSettings::smoothness`]).
//! 6. **Split.** A region may hold several touching objects: Felzenszwalb–Huttenlocher
//!    merging on the adjacency graph of 6x6-pixel cells described by their colour
//!    histograms, then merging of adjacent regions whose histograms agree, so that a
//!    printed object's several colours stay one object and two objects that touch along a
//!    line do not ([`LbpSettings::split`]).
//! 7. **Blobs.** Holes inside one region are filled (lbpExtract fills its contours),
//!    regions outside the arc-length window go, and the rest become the label image through
//!    [`BlobFilter::apply`] (`min_area`, `max_area`, `top_bound`).
//!
//! All pixel thresholds assume 320x240 images, as lbpExtract's do. Candidates of fewer than
//! a quarter of `min_area` pixels are dropped before their graph cut.
//!
//! ```
//! use iolite_segmentation::{LbpSegmenter, LbpSettings, RgbImage, SegmentationInput, Segmenter};
//!
//! // A grey table with a fine weave, and a red square of 40 x 40 pixels on it.
//! let (w, h) = (160u32, 120u32);
//! let mut rgb = Vec::new();
//! for v in 0..h {
//!     for u in 0..w {
//!         let object = (60..100).contains(&u) && (50..90).contains(&v);
//!         let weave = if (u + v) % 2 == 0 { 20 } else { 0 };
//!         rgb.extend_from_slice(&if object { [200, 30, 30] } else { [100 + weave, 100 + weave, 100] });
//!     }
//! }
//! let mut lbp = LbpSegmenter::new(LbpSettings::default())?;
//! let image = RgbImage::new(w, h, &rgb)?;
//! let labels = lbp.segment(&SegmentationInput { image, cloud: None })?;
//! let blobs = labels.blobs();
//! assert_eq!(blobs.len(), 1);
//! assert_eq!((blobs[0].tlx, blobs[0].tly, blobs[0].area), (60.0, 50.0, 1600));
//! # Ok::<(), iolite_segmentation::SegmentationError>(())
//! ```

mod colour;
mod grabcut;
mod maxflow;
mod regions;
mod split;
mod texture;

use serde::{Deserialize, Serialize};

use crate::labels::{BlobFilter, LabelImage, SegmentationError};
use crate::segmenter::{SegmentationInput, Segmenter};
use colour::Model;
use grabcut::{BoxCut, Frame};
use rayon::prelude::*;
use regions::UnionFind;

/// The settings of [`LbpSegmenter`]: lbpExtract's parameters under their snake_case names,
/// with lbpExtract's code defaults, and a few of iolite's own.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LbpSettings {
    /// Radius of the VAR-LBP circle, pixels (lbpExtract `Radius`, 5).
    pub radius: u32,
    /// Samples on the VAR-LBP circle (lbpExtract `Neighbours`, 8; 1 to 32).
    pub neighbours: u32,
    /// A blob's centroid must lie below this row (lbpExtract `TopBound`, 40).
    pub top_bound: u32,
    /// Shortest outline of a blob, pixels (lbpExtract `MinArcLength`, 75).
    pub min_arc_length: u32,
    /// Longest outline of a blob, pixels (lbpExtract `MaxArcLength`, 1000).
    pub max_arc_length: u32,
    /// Smallest blob, pixels (lbpExtract `MinArea`, 300).
    pub min_area: u32,
    /// Largest blob, pixels (lbpExtract `MaxArea`, 6000).
    pub max_area: u32,
    /// Side of the opening that removes thin lines of table texture, pixels (lbpExtract
    /// `MinWidth`, 3).
    pub min_width: u32,
    /// GrabCut rounds per candidate, at most (lbpExtract `NumIteration`, 5): the colour
    /// models are re-learnt up to `num_iteration - 1` times, then cut once; 0 skips the graph
    /// cut and keeps the candidates as they are.
    pub num_iteration: u32,
    /// Pixels added around each reported box (lbpExtract `bbOffset`, 0).
    pub bb_offset: u32,
    /// How far the graph cut may move a candidate's outline, pixels (iolite, 10); the box
    /// it works in is the candidate's grown by this.
    pub margin: u32,
    /// Weight of the graph cut's smoothness term against its colour terms (iolite, 10;
    /// GrabCut's γ, 50 there, weighs Gaussian-mixture costs, flatter than these histograms').
    pub smoothness: f32,
    /// How much more likely under the objects' model than under the table's a pixel must be,
    /// on average over 5x5 pixels, to start a candidate: a natural log (iolite, 1.0).
    pub threshold: f32,
    /// VAR-LBP above which a pixel counts as textured, grey levels squared (iolite, 150: a
    /// standard deviation of about 12 grey levels around the circle).
    pub texture_threshold: f32,
    /// Whether regions are split into the touching objects they hold (iolite, true).
    pub split: bool,
}

impl Default for LbpSettings {
    fn default() -> Self {
        Self {
            radius: 5,
            neighbours: 8,
            top_bound: 40,
            min_arc_length: 75,
            max_arc_length: 1000,
            min_area: 300,
            max_area: 6000,
            min_width: 3,
            num_iteration: 5,
            bb_offset: 0,
            margin: 10,
            smoothness: 10.0,
            threshold: 1.0,
            texture_threshold: 150.0,
            split: true,
        }
    }
}

impl LbpSettings {
    /// Checks every value.
    ///
    /// # Errors
    /// [`SegmentationError::Setting`] naming the first bad one.
    pub fn validate(&self) -> Result<(), SegmentationError> {
        let bad = |m: String| Err(SegmentationError::Setting(m));
        if !(1..=32).contains(&self.radius) {
            return bad(format!("radius {} is not in 1..=32", self.radius));
        }
        if !(1..=32).contains(&self.neighbours) {
            return bad(format!("neighbours {} is not in 1..=32", self.neighbours));
        }
        if self.min_arc_length > self.max_arc_length {
            return bad(format!(
                "min_arc_length {} is above max_arc_length {}",
                self.min_arc_length, self.max_arc_length
            ));
        }
        if self.min_width > 64 {
            return bad(format!("min_width {} is above 64", self.min_width));
        }
        if self.num_iteration > 100 {
            return bad(format!("num_iteration {} is above 100", self.num_iteration));
        }
        if self.margin > 1000 {
            return bad(format!("margin {} is above 1000", self.margin));
        }
        if !(self.smoothness.is_finite() && (0.0..=1e4).contains(&self.smoothness)) {
            return bad(format!(
                "smoothness {} is not in [0, 10000]",
                self.smoothness
            ));
        }
        if !(self.threshold.is_finite() && self.threshold.abs() <= 100.0) {
            return bad(format!(
                "threshold {} is not in [-100, 100]",
                self.threshold
            ));
        }
        if !(self.texture_threshold.is_finite() && self.texture_threshold >= 0.0) {
            return bad(format!(
                "texture_threshold {} is not a finite variance",
                self.texture_threshold
            ));
        }
        self.blob_filter().validate()
    }

    /// The area and position filter these settings give (`min_area`, `max_area`,
    /// `top_bound`, `bb_offset`; lbpExtract's border of 3).
    pub fn blob_filter(&self) -> BlobFilter {
        BlobFilter {
            min_area: self.min_area,
            max_area: self.max_area,
            top_bound: self.top_bound,
            bb_offset: self.bb_offset,
            ..BlobFilter::default()
        }
    }
}

/// Stretches the border band is cut into.
const STRETCHES: usize = 20;
/// Share of a stretch (percent) a colour must cover to be seen there.
const STRETCH_SHARE: u32 = 10;
/// Stretches a colour must be seen in to be the table's.
const STRETCH_SUPPORT: usize = 5;
/// Weight of the shadowed copies of the table's bins (see `Model::add_lit`).
const SHADOW: f32 = 0.5;
/// Floor on a model's bin probability.
const FLOOR: f32 = 1e-5;
/// Bound on how much the objects' share of the image may count against them (a natural
/// log), so that a small object in a large image still stands out.
const PRIOR_CAP: f32 = 1.0;
/// Bound on one pixel's log-likelihood ratio before averaging.
const RATIO_CLAMP: f32 = 5.0;
/// The split's knobs: FH's `k`, the histogram distance under which regions merge, and the
/// size under which a region joins its neighbour.
const SPLIT: split::SplitOptions = split::SplitOptions {
    k: 10.0,
    merge: 0.3,
    min_size: 100,
};

/// The `lbp-extract` segmenter; see the [module documentation](self). Its buffers are kept
/// from frame to frame, and frames may change size.
///
/// [`Segmenter::segment`] ignores the cloud and refuses ([`SegmentationError::Input`]) an
/// image smaller than `2 radius + 3` pixels on a side.
///
/// # Performance
/// About 7 to 10 ms of one core for a 320x240 frame of a few objects, 13 to 20 ms when
/// objects fill much of it; the graph cuts of separate candidates run in parallel (rayon).
#[derive(Debug)]
pub struct LbpSegmenter {
    settings: LbpSettings,
    filter: BlobFilter,
    width: usize,
    height: usize,
    grey: Vec<u8>,
    lbp: Vec<u8>,
    var: Vec<f32>,
    bins: Vec<u16>,
    ratio: Vec<f32>,
    smooth: Vec<f32>,
    scratch: Vec<f32>,
    mask: Vec<u8>,
    tmp: Vec<u8>,
    stretch_hist: Vec<u32>,
    band: Vec<(u32, u8)>,
    band_size: (usize, usize),
    cand: Vec<u32>,
    regions: Vec<u32>,
    stats: Vec<(u32, u32)>,
    uf: UnionFind,
    table: Model,
    objects: Model,
    boxes: Vec<(usize, usize, usize, usize, u32)>,
    cuts: Vec<BoxCut>,
    splitter: split::Splitter,
}

impl LbpSegmenter {
    /// A segmenter with `settings`.
    ///
    /// # Errors
    /// [`SegmentationError::Setting`] when a setting is out of range.
    pub fn new(settings: LbpSettings) -> Result<Self, SegmentationError> {
        settings.validate()?;
        Ok(Self {
            settings,
            filter: settings.blob_filter(),
            width: 0,
            height: 0,
            grey: Vec::new(),
            lbp: Vec::new(),
            var: Vec::new(),
            bins: Vec::new(),
            ratio: Vec::new(),
            smooth: Vec::new(),
            scratch: Vec::new(),
            mask: Vec::new(),
            tmp: Vec::new(),
            stretch_hist: Vec::new(),
            band: Vec::new(),
            band_size: (0, 0),
            cand: Vec::new(),
            regions: Vec::new(),
            stats: Vec::new(),
            uf: UnionFind::default(),
            table: Model::default(),
            objects: Model::default(),
            boxes: Vec::new(),
            cuts: Vec::new(),
            splitter: split::Splitter::default(),
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &LbpSettings {
        &self.settings
    }

    /// Replaces the settings (lbpExtract's `set` RPC words, `resetAllValues`).
    ///
    /// # Errors
    /// [`SegmentationError::Setting`] when a setting is out of range; the old ones stay.
    pub fn set_settings(&mut self, settings: LbpSettings) -> Result<(), SegmentationError> {
        settings.validate()?;
        self.settings = settings;
        self.filter = settings.blob_filter();
        Ok(())
    }

    /// Width and height of the last frame segmented (0 x 0 before the first).
    pub fn size(&self) -> (u32, u32) {
        (self.width as u32, self.height as u32)
    }

    /// The original 3x3 LBP code of every pixel of the last frame, row-major (lbpExtract's
    /// `/lbp:o` image).
    pub fn lbp_image(&self) -> &[u8] {
        &self.lbp
    }

    /// The VAR-LBP local variance of every pixel of the last frame, grey levels squared.
    pub fn variance_map(&self) -> &[f32] {
        &self.var
    }

    /// 255 where the last frame's pixels started a candidate object, 0 elsewhere (the
    /// binarised map lbpExtract publishes on `/contourslbp:o`).
    pub fn candidate_mask(&self) -> &[u8] {
        &self.mask
    }

    fn features(&mut self, rgb: &[u8]) {
        let (w, h) = (self.width, self.height);
        texture::grey(rgb, &mut self.grey);
        texture::lbp_3x3(&self.grey, w, h, &mut self.lbp);
        texture::variance(
            &self.grey,
            w,
            h,
            self.settings.radius,
            self.settings.neighbours,
            &mut self.var,
            &mut self.scratch,
        );
        colour::bins(
            rgb,
            &self.var,
            self.settings.texture_threshold,
            &mut self.bins,
        );
    }

    /// Learns the table and object models and thresholds their ratio into `mask`.
    fn candidates(&mut self) {
        let (w, h) = (self.width, self.height);
        if self.band.is_empty() || self.band_size != (w, h) {
            band_stretches(w, h, &mut self.band);
            self.band_size = (w, h);
        }
        // A colour only counts as table when it is common in several stretches of the
        // band, so an object cut by the border is not table.
        self.stretch_hist.clear();
        self.stretch_hist.resize(STRETCHES * colour::COARSE, 0);
        let mut stretch_n = [0u32; STRETCHES];
        for &(p, s) in &self.band {
            let k = colour::coarse(self.bins[p as usize]);
            self.stretch_hist[s as usize * colour::COARSE + k] += 1;
            stretch_n[s as usize] += 1;
        }
        let mut support = [0u8; colour::COARSE];
        for (s, &n) in stretch_n.iter().enumerate() {
            for (k, sup) in support.iter_mut().enumerate() {
                let c = self.stretch_hist[s * colour::COARSE + k];
                *sup += u8::from(c > 0 && c * 100 >= n * STRETCH_SHARE);
            }
        }
        // First pass: the border band against everything else.
        self.table.clear();
        self.objects.clear();
        for &b in &self.bins {
            self.objects.add(b, 1.0);
        }
        for &(p, _) in &self.band {
            let b = self.bins[p as usize];
            self.objects.add(b, -1.0);
            if usize::from(support[colour::coarse(b)]) >= STRETCH_SUPPORT {
                self.table.add_lit(b, 1.0, SHADOW);
            }
        }
        self.table.finish(FLOOR);
        self.objects.finish(FLOOR);
        self.ratio_map();
        let thr = self.settings.threshold;
        // Second pass: both models from the first split, with the prior of its sizes.
        self.table.clear();
        self.objects.clear();
        let mut n_obj = 0usize;
        for (p, &b) in self.bins.iter().enumerate() {
            if self.smooth[p] > thr {
                self.objects.add(b, 1.0);
                n_obj += 1;
            } else {
                self.table.add_lit(b, 1.0, SHADOW);
            }
        }
        let n_obj = n_obj.max(1) as f32;
        let n_tab = (self.bins.len() as f32 - n_obj).max(1.0);
        let prior = (n_obj / n_tab).ln().max(-PRIOR_CAP);
        self.table.finish(FLOOR);
        self.objects.finish(FLOOR);
        self.ratio_map();
        self.mask.clear();
        self.mask
            .extend(self.smooth.iter().map(|&r| u8::from(r + prior > 0.0)));
        regions::open(
            &mut self.mask,
            w,
            h,
            self.settings.min_width as usize,
            &mut self.tmp,
        );
    }

    /// `smooth`: the box-averaged log-likelihood ratio of objects against table.
    fn ratio_map(&mut self) {
        self.ratio.clear();
        self.ratio.extend(self.bins.iter().map(|&b| {
            (self.table.cost[b as usize] - self.objects.cost[b as usize])
                .clamp(-RATIO_CLAMP, RATIO_CLAMP)
        }));
        regions::box_mean(
            &self.ratio,
            self.width,
            self.height,
            2,
            &mut self.scratch,
            &mut self.smooth,
        );
    }

    /// GrabCut inside the box of every candidate component; writes `regions`.
    fn graph_cuts(&mut self, rgb: &[u8], count: u32) {
        let (w, h) = (self.width, self.height);
        self.regions.clear();
        self.regions.resize(w * h, 0);
        if self.settings.num_iteration == 0 {
            self.regions.copy_from_slice(&self.cand);
            return;
        }
        // Boxes of the candidates.
        self.boxes.clear();
        self.boxes
            .resize(count as usize + 1, (usize::MAX, usize::MAX, 0, 0, 0));
        for (p, &c) in self.cand.iter().enumerate() {
            if c != 0 {
                let b = &mut self.boxes[c as usize];
                let (u, v) = (p % w, p / w);
                b.0 = b.0.min(u);
                b.1 = b.1.min(v);
                b.2 = b.2.max(u);
                b.3 = b.3.max(v);
                b.4 += 1;
            }
        }
        let m = self.settings.margin as usize;
        let min_seed = (self.settings.min_area / 4).max(1);
        let mut jobs = 0;
        for c in 1..=count {
            let (u0, v0, u1, v1, area) = self.boxes[c as usize];
            if area < min_seed {
                continue;
            }
            // One more than the reach: the frame is held on the table side.
            let (u0, v0) = (u0.saturating_sub(m + 1), v0.saturating_sub(m + 1));
            let (u1, v1) = ((u1 + m + 1).min(w - 1), (v1 + m + 1).min(h - 1));
            if self.cuts.len() <= jobs {
                self.cuts.push(BoxCut::default());
            }
            self.cuts[jobs].prepare(c, (u0, v0, u1 - u0 + 1, v1 - v0 + 1));
            jobs += 1;
        }
        let frame = Frame {
            rgb,
            bins: &self.bins,
            cand: &self.cand,
            width: w,
            table: &self.table,
            shadow: SHADOW,
            smoothness: self.settings.smoothness,
            rounds: self.settings.num_iteration,
            reach: self.settings.margin,
        };
        self.cuts[..jobs]
            .par_iter_mut()
            .for_each(|cut| cut.run(&frame));
        // Where boxes overlap, the first candidate keeps a pixel.
        for cut in &self.cuts[..jobs] {
            let (bu, bv, bw, _) = cut.rect;
            for (i, &is) in cut.inside.iter().enumerate() {
                let p = (bv + i / bw) * w + bu + i % bw;
                if is && self.regions[p] == 0 {
                    self.regions[p] = cut.label;
                }
            }
        }
    }

    /// Drops regions outside the arc-length window (in place).
    fn arc_filter(&mut self) {
        let (w, h) = (self.width, self.height);
        let count = self.regions.iter().copied().max().unwrap_or(0);
        regions::area_perimeter(&self.regions, w, h, count, &mut self.stats);
        let (lo, hi) = (self.settings.min_arc_length, self.settings.max_arc_length);
        for r in self.regions.iter_mut() {
            if *r != 0 {
                let per = self.stats[*r as usize].1;
                if per < lo || per > hi {
                    *r = 0;
                }
            }
        }
    }
}

/// The pixels of the border band of a `w x h` image (a 24th of its smaller side, at least
/// 2 pixels) with the stretch each lies in: the band cut into [`STRETCHES`] equal stretches
/// along the border, clockwise from the top-left corner.
fn band_stretches(w: usize, h: usize, out: &mut Vec<(u32, u8)>) {
    out.clear();
    let band = (w.min(h) / 24).max(2);
    let perimeter = 2 * (w + h);
    for v in 0..h {
        for u in 0..w {
            let d = [v, w - 1 - u, h - 1 - v, u];
            let side = (0..4).min_by_key(|&k| d[k]).unwrap_or(0);
            if d[side] >= band {
                continue;
            }
            let along = match side {
                0 => u,
                1 => w + v,
                2 => w + h + (w - 1 - u),
                _ => 2 * w + h + (h - 1 - v),
            };
            out.push(((v * w + u) as u32, (along * STRETCHES / perimeter) as u8));
        }
    }
}

impl Segmenter for LbpSegmenter {
    fn segment(&mut self, input: &SegmentationInput<'_>) -> Result<LabelImage, SegmentationError> {
        let img = input.image;
        let (w, h) = (img.width() as usize, img.height() as usize);
        let least = 2 * self.settings.radius as usize + 3;
        if w < least || h < least {
            return Err(SegmentationError::Input(format!(
                "a {w}x{h} image is smaller than {least}x{least}, the least radius {} needs",
                self.settings.radius
            )));
        }
        self.width = w;
        self.height = h;
        self.features(img.data());
        self.candidates();
        let count = regions::components(&self.mask, w, h, true, &mut self.cand, &mut self.uf);
        self.graph_cuts(img.data(), count);
        if self.settings.split {
            self.splitter
                .split(&mut self.regions, &self.bins, w, h, SPLIT);
        }
        // `cand` is spent: it serves as scratch from here on.
        regions::fill_holes(
            &mut self.regions,
            w,
            h,
            &mut self.tmp,
            &mut self.cand,
            &mut self.uf,
        );
        self.arc_filter();
        for m in self.mask.iter_mut() {
            *m *= 255;
        }
        self.filter.apply(img.width(), img.height(), &self.regions)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{RgbImage, score_frame};

    /// A deterministic hash of a pixel, in [0, 1).
    fn noise(u: u32, v: u32, salt: u32) -> f32 {
        let mut x = u.wrapping_mul(0x9E37_79B1) ^ v.wrapping_mul(0x85EB_CA77) ^ salt;
        x ^= x >> 15;
        x = x.wrapping_mul(0x2C1B_3C6D);
        x ^= x >> 12;
        (x & 0xFFFF) as f32 / 65536.0
    }

    /// What a pixel shows.
    #[derive(Clone, Copy)]
    enum Look {
        /// A plain grey table with sensor noise.
        Grey,
        /// A fine two-tone weave of threads two pixels wide.
        Weave,
        /// Wood: brown bands, a few pixels apart, with grain.
        Wood,
        /// A plain colour.
        Plain([f32; 3]),
        /// Print: red ink on white paper in cells of 3 pixels.
        Print,
    }

    fn colour(look: Look, u: u32, v: u32) -> [f32; 3] {
        let n = 6.0 * (noise(u, v, 1) - 0.5);
        match look {
            Look::Grey => [130.0 + n, 128.0 + n, 124.0 + n],
            Look::Weave => {
                let k = if (u / 2 + v / 2).is_multiple_of(2) {
                    1.0
                } else {
                    0.7
                };
                [150.0 * k + n, 140.0 * k + n, 120.0 * k + n]
            }
            Look::Wood => {
                let band = 0.5 + 0.5 * (u as f32 * 0.3 + 2.0 * (v as f32 * 0.05).sin()).sin();
                let k = 0.7 + 0.3 * band + 0.1 * noise(u / 3, v, 2);
                [160.0 * k + n, 105.0 * k + n, 60.0 * k + n]
            }
            Look::Plain(c) => [c[0] + n, c[1] + n, c[2] + n],
            Look::Print => {
                if noise(u / 3, v / 3, 3) < 0.5 {
                    [200.0 + n, 30.0 + n, 30.0 + n]
                } else {
                    [235.0 + n, 232.0 + n, 225.0 + n]
                }
            }
        }
    }

    /// Left column, top row, right and bottom ends (exclusive) of a rectangle.
    type Rect = (u32, u32, u32, u32);

    /// A scene: the table's look, then rectangles `(u0, v0, u1, v1)` (exclusive ends) of
    /// objects, each also its ground-truth label `i + 1`.
    fn scene(w: u32, h: u32, table: Look, objects: &[(Rect, Look)]) -> (Vec<u8>, LabelImage) {
        let mut rgb = Vec::with_capacity((3 * w * h) as usize);
        let mut truth = LabelImage::new(w, h);
        for v in 0..h {
            for u in 0..w {
                let mut look = table;
                for (i, &((u0, v0, u1, v1), l)) in objects.iter().enumerate() {
                    if (u0..u1).contains(&u) && (v0..v1).contains(&v) {
                        look = l;
                        truth.data_mut()[(v * w + u) as usize] = i as u8 + 1;
                    }
                }
                rgb.extend(colour(look, u, v).map(|c| c.round().clamp(0.0, 255.0) as u8));
            }
        }
        (rgb, truth)
    }

    fn run(lbp: &mut LbpSegmenter, w: u32, h: u32, rgb: &[u8]) -> LabelImage {
        let image = RgbImage::new(w, h, rgb).unwrap();
        lbp.segment(&SegmentationInput { image, cloud: None })
            .unwrap()
    }

    fn default_segmenter() -> LbpSegmenter {
        LbpSegmenter::new(LbpSettings::default()).unwrap()
    }

    #[test]
    fn defaults_are_lbp_extracts() {
        let s = LbpSettings::default();
        assert_eq!((s.radius, s.neighbours, s.top_bound), (5, 8, 40));
        assert_eq!((s.min_arc_length, s.max_arc_length), (75, 1000));
        assert_eq!((s.min_area, s.max_area, s.min_width), (300, 6000, 3));
        assert_eq!((s.num_iteration, s.bb_offset), (5, 0));
        assert!(s.validate().is_ok());
        let f = s.blob_filter();
        assert_eq!(
            (f.min_area, f.max_area, f.top_bound, f.bb_offset),
            (300, 6000, 40, 0)
        );
    }

    #[test]
    fn a_printed_object_on_a_plain_table_is_one_blob() {
        let (w, h) = (320, 240);
        let (rgb, truth) = scene(w, h, Look::Grey, &[((140, 100, 190, 150), Look::Print)]);
        let mut lbp = default_segmenter();
        let labels = run(&mut lbp, w, h, &rgb);
        let blobs = labels.blobs();
        assert_eq!(blobs.len(), 1, "{blobs:?}");
        let s = score_frame(&labels, &truth, 50).unwrap();
        assert!(s.objects[0].iou > 0.95, "{s:?}");
        assert_eq!(
            (blobs[0].tlx, blobs[0].tly, blobs[0].brx, blobs[0].bry),
            (140.0, 100.0, 189.0, 149.0)
        );
        assert_eq!(lbp.lbp_image().len(), (w * h) as usize);
        assert_eq!(lbp.variance_map().len(), (w * h) as usize);
        assert!(lbp.candidate_mask().iter().all(|&m| m == 0 || m == 255));
        assert_eq!(lbp.size(), (w, h));
    }

    #[test]
    fn a_plain_object_on_a_wooden_table_is_one_blob() {
        let (w, h) = (320, 240);
        let green = Look::Plain([90.0, 160.0, 60.0]);
        let (rgb, truth) = scene(w, h, Look::Wood, &[((100, 90, 150, 130), green)]);
        let labels = run(&mut default_segmenter(), w, h, &rgb);
        let s = score_frame(&labels, &truth, 50).unwrap();
        assert_eq!(labels.blobs().len(), 1);
        assert!(s.objects[0].iou > 0.95, "{s:?}");
    }

    #[test]
    fn two_separate_objects_are_two_blobs_numbered_left_to_right() {
        let (w, h) = (320, 240);
        let blue = Look::Plain([40.0, 70.0, 190.0]);
        let objects = [
            ((200, 120, 240, 170), Look::Print),
            ((60, 100, 100, 140), blue),
        ];
        let (rgb, truth) = scene(w, h, Look::Weave, &objects);
        let labels = run(&mut default_segmenter(), w, h, &rgb);
        let blobs = labels.blobs();
        assert_eq!(blobs.len(), 2, "{blobs:?}");
        assert!(blobs[0].tlx < blobs[1].tlx);
        let s = score_frame(&labels, &truth, 50).unwrap();
        assert!(s.objects.iter().all(|o| o.iou > 0.9), "{s:?}");
        assert_eq!(
            s.objects[1].matched, 1,
            "the blue one, on the left, is blob 1"
        );
    }

    #[test]
    fn touching_objects_of_different_colours_are_split() {
        let (w, h) = (320, 240);
        let yellow = Look::Plain([220.0, 190.0, 40.0]);
        let objects = [
            ((120, 100, 160, 150), Look::Print),
            ((160, 105, 200, 150), yellow),
        ];
        let (rgb, truth) = scene(w, h, Look::Grey, &objects);
        let labels = run(&mut default_segmenter(), w, h, &rgb);
        let s = score_frame(&labels, &truth, 50).unwrap();
        assert_eq!((s.missed, s.merged), (0, 0), "{s:?}");
        assert!(s.objects.iter().all(|o| o.iou > 0.85), "{s:?}");
        let whole = LbpSettings {
            split: false,
            ..LbpSettings::default()
        };
        let labels = run(&mut LbpSegmenter::new(whole).unwrap(), w, h, &rgb);
        assert_eq!(score_frame(&labels, &truth, 50).unwrap().merged, 1);
    }

    #[test]
    fn an_empty_table_gives_no_blob() {
        let (w, h) = (320, 240);
        let mut lbp = default_segmenter();
        for table in [Look::Grey, Look::Weave, Look::Wood] {
            let (rgb, _) = scene(w, h, table, &[]);
            assert!(run(&mut lbp, w, h, &rgb).blobs().is_empty());
        }
    }

    #[test]
    fn a_shadow_is_table() {
        let (w, h) = (320, 240);
        let blue = Look::Plain([40.0, 70.0, 190.0]);
        let (mut rgb, truth) = scene(w, h, Look::Wood, &[((140, 100, 180, 150), blue)]);
        // The object's shadow: the table at 40 % of the light, to its right.
        for v in 105..150 {
            for u in 180..205 {
                for c in 0..3 {
                    let i = 3 * (v * w + u) as usize + c;
                    rgb[i] = (f32::from(rgb[i]) * 0.4) as u8;
                }
            }
        }
        let labels = run(&mut default_segmenter(), w, h, &rgb);
        let s = score_frame(&labels, &truth, 50).unwrap();
        assert!(s.objects[0].iou > 0.9, "{s:?}");
    }

    #[test]
    fn an_object_cut_by_the_border_does_not_hide_another_of_its_colour() {
        let (w, h) = (320, 240);
        let red = Look::Plain([200.0, 40.0, 40.0]);
        let objects = [((0, 120, 30, 170), red), ((150, 100, 190, 140), red)];
        let (rgb, truth) = scene(w, h, Look::Weave, &objects);
        let labels = run(&mut default_segmenter(), w, h, &rgb);
        let s = score_frame(&labels, &truth, 50).unwrap();
        assert_eq!(s.missed, 0, "{s:?}");
    }

    #[test]
    fn the_filters_apply() {
        let (w, h) = (320, 240);
        let blue = Look::Plain([40.0, 70.0, 190.0]);
        // 40 x 40 = 1600 pixels, centroid at row 30: above top_bound.
        let (rgb, _) = scene(w, h, Look::Grey, &[((100, 10, 140, 50), blue)]);
        assert!(run(&mut default_segmenter(), w, h, &rgb).blobs().is_empty());
        let no_top = LbpSettings {
            top_bound: 0,
            ..LbpSettings::default()
        };
        let mut lbp = LbpSegmenter::new(no_top).unwrap();
        assert_eq!(run(&mut lbp, w, h, &rgb).blobs().len(), 1);
        let small = LbpSettings {
            top_bound: 0,
            max_area: 1000,
            ..LbpSettings::default()
        };
        lbp.set_settings(small).unwrap();
        assert!(
            run(&mut lbp, w, h, &rgb).blobs().is_empty(),
            "over max_area"
        );
        let short = LbpSettings {
            top_bound: 0,
            max_arc_length: 100,
            ..LbpSettings::default()
        };
        lbp.set_settings(short).unwrap();
        assert!(
            run(&mut lbp, w, h, &rgb).blobs().is_empty(),
            "outline of 156 pixels"
        );
    }

    #[test]
    fn without_graph_cut_the_candidates_are_the_blobs() {
        let (w, h) = (320, 240);
        let (rgb, truth) = scene(w, h, Look::Grey, &[((140, 100, 190, 150), Look::Print)]);
        let raw = LbpSettings {
            num_iteration: 0,
            ..LbpSettings::default()
        };
        let labels = run(&mut LbpSegmenter::new(raw).unwrap(), w, h, &rgb);
        assert!(score_frame(&labels, &truth, 50).unwrap().objects[0].iou > 0.8);
    }

    #[test]
    fn sizes_change_between_frames_and_odd_ones_work() {
        let mut lbp = default_segmenter();
        let blue = Look::Plain([40.0, 70.0, 190.0]);
        for (w, h) in [(320, 240), (161, 97), (320, 240), (640, 480)] {
            let (u0, v0) = (w / 2 - 12, h / 2 - 10);
            let (rgb, truth) = scene(w, h, Look::Weave, &[((u0, v0, u0 + 24, v0 + 20), blue)]);
            let labels = run(&mut lbp, w, h, &rgb);
            assert_eq!((labels.width(), labels.height()), (w, h));
            assert_eq!(lbp.lbp_image().len(), (w * h) as usize);
            let s = score_frame(&labels, &truth, 50).unwrap();
            assert!(s.objects[0].iou > 0.9, "{w}x{h}: {s:?}");
        }
    }

    #[test]
    fn the_same_frame_gives_the_same_labels() {
        let (w, h) = (320, 240);
        let objects = [((140, 100, 190, 150), Look::Print)];
        let (rgb, _) = scene(w, h, Look::Wood, &objects);
        let mut lbp = default_segmenter();
        let first = run(&mut lbp, w, h, &rgb);
        assert_eq!(run(&mut lbp, w, h, &rgb), first);
    }

    #[test]
    fn bad_input_and_settings_are_refused() {
        let mut lbp = default_segmenter();
        let rgb = vec![0u8; 3 * 12 * 12];
        let image = RgbImage::new(12, 12, &rgb).unwrap();
        assert!(matches!(
            lbp.segment(&SegmentationInput { image, cloud: None }),
            Err(SegmentationError::Input(_))
        ));
        assert!(RgbImage::new(12, 12, &rgb[1..]).is_err());
        let d = LbpSettings::default();
        for bad in [
            LbpSettings { radius: 0, ..d },
            LbpSettings { neighbours: 0, ..d },
            LbpSettings {
                min_area: 7000,
                ..d
            },
            LbpSettings {
                min_arc_length: 2000,
                ..d
            },
            LbpSettings {
                smoothness: f32::NAN,
                ..d
            },
            LbpSettings {
                smoothness: f32::INFINITY,
                ..d
            },
            LbpSettings {
                smoothness: -1.0,
                ..d
            },
            LbpSettings {
                threshold: f32::NAN,
                ..d
            },
            LbpSettings {
                texture_threshold: f32::INFINITY,
                ..d
            },
        ] {
            assert!(
                matches!(bad.validate(), Err(SegmentationError::Setting(_))),
                "{bad:?}"
            );
            assert!(LbpSegmenter::new(bad).is_err());
            assert!(lbp.set_settings(bad).is_err());
        }
        assert_eq!(
            lbp.settings(),
            &d,
            "a refused change keeps the old settings"
        );
    }
}
