//! # iolite-stereo
//!
//! Dense disparity of a rectified stereo pair, the matcher of iolite's `sfm` module:
//!
//! 1. **census transform** of both images (a 9x7 window, 62 comparisons with the centre
//!    packed in four 16-bit words), so the cost is robust to the exposure difference of the
//!    two eyes;
//! 2. **matching cost**: the Hamming distance of the census words, for every pixel and every
//!    disparity `0..max_disp`;
//! 3. **semi-global matching** along 8 paths (Hirschmüller 2008), with the large penalty
//!    `P2` lowered across intensity edges; the four paths that run down the image and the
//!    four that run up are aggregated on two threads at once;
//! 4. **winner-take-all** with a uniqueness test, **sub-pixel** refinement (parabola through
//!    the aggregated costs), and a **left-right consistency check** against the right image's
//!    disparity (read from the same aggregated volume);
//! 5. **speckle filtering** (small regions of similar disparity are removed, found with a
//!    union-find over the runs of each row) and, only when asked, **hole filling** from the
//!    background side of each row.
//!
//! Invalid pixels are `f32::INFINITY` in the output; nothing is guessed unless
//! [`Params::fill_holes`] says so. The inner loops run over the disparities of a pixel,
//! contiguous in memory, in 16-bit lanes. Where the CPU has AVX-512 (F, BW, BITALG) the
//! matching cost, the aggregation and the winner-take-all run in hand-written kernels
//! (`std::arch`, chosen at run time, only for lane counts that are multiples of 32); the
//! portable code they are checked against runs everywhere else, compiled for AVX-512, AVX2
//! and SSE4.2 with a run-time choice (`multiversion`). Rows run in parallel with rayon.
//!
//! ```
//! use iolite_stereo::{GrayImage, Matcher, Params};
//! // A random texture shifted by 5 pixels: the matcher finds disparity 5.
//! let (w, h) = (64, 32);
//! let mut seed = 7u32;
//! let left: Vec<u8> = (0..w * h).map(|_| { seed = seed.wrapping_mul(1664525).wrapping_add(1013904223); (seed >> 24) as u8 }).collect();
//! let right: Vec<u8> = (0..w * h).map(|i| { let (x, y) = (i % w, i / w); left[y * w + (x + 5).min(w - 1)] }).collect();
//! let mut matcher = Matcher::new(Params { max_disp: 16, ..Params::default() }).unwrap();
//! let disp = matcher.compute(&GrayImage::new(w, h, &left).unwrap(), &GrayImage::new(w, h, &right).unwrap()).unwrap();
//! let d = disp.get(40, 16);
//! assert!((d - 5.0).abs() < 0.5, "{d}");
//! ```

#[cfg(target_arch = "x86_64")]
mod avx512;
mod census;
mod eval;
mod filter;
mod select;
mod sgm;

use std::sync::atomic::AtomicU8;

use thiserror::Error;

pub use eval::{BadPixelRates, GroundTruth, evaluate};

/// A borrowed 8-bit grey image, rows packed.
#[derive(Debug, Clone, Copy)]
pub struct GrayImage<'a> {
    width: usize,
    height: usize,
    data: &'a [u8],
}

impl<'a> GrayImage<'a> {
    /// Wraps `data` (`width * height` bytes, row after row).
    ///
    /// # Errors
    /// [`StereoError::Size`] when the length does not match or a side is 0.
    pub fn new(width: usize, height: usize, data: &'a [u8]) -> Result<Self, StereoError> {
        if width == 0 || height == 0 || width.checked_mul(height) != Some(data.len()) {
            return Err(StereoError::Size(format!(
                "a {width}x{height} image needs {} bytes, got {}",
                width.saturating_mul(height),
                data.len()
            )));
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The pixels, row after row.
    pub fn data(&self) -> &'a [u8] {
        self.data
    }
}

/// A disparity image of the left view: pixels, `f32::INFINITY` where invalid.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Disparity {
    /// Width in pixels.
    pub width: usize,
    /// Height in pixels.
    pub height: usize,
    /// Disparities (left x minus right x), row after row; `f32::INFINITY` = invalid.
    pub data: Vec<f32>,
}

impl Disparity {
    /// The disparity at (x, y) (`INFINITY` if invalid or outside).
    pub fn get(&self, x: usize, y: usize) -> f32 {
        if x < self.width && y < self.height {
            self.data[y * self.width + x]
        } else {
            f32::INFINITY
        }
    }

    /// The fraction of valid pixels.
    pub fn valid_fraction(&self) -> f64 {
        let valid = self.data.iter().filter(|d| d.is_finite()).count();
        valid as f64 / self.data.len().max(1) as f64
    }
}

/// Matcher settings. The defaults are tuned on the Middlebury 2003 pairs at quarter size and
/// on iolite's synthetic iCub recordings (320x240).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Params {
    /// Disparities searched: `0..max_disp` (1 to 256).
    pub max_disp: usize,
    /// Penalty of a disparity change of one pixel between neighbours (census bits).
    pub p1: u16,
    /// Penalty of a larger change, in flat regions.
    pub p2: u16,
    /// The smallest large-change penalty, reached across strong intensity edges.
    pub p2_min: u16,
    /// Uniqueness margin, percent: the best cost must beat every cost more than one
    /// disparity away by this much, else the pixel is invalid (0 turns the test off).
    pub uniqueness: u16,
    /// Largest difference between the left disparity and the right image's disparity at the
    /// matching pixel (pixels); `None` turns the left-right check off.
    pub lr_max_diff: Option<u16>,
    /// Regions of similar disparity smaller than this many pixels are invalidated (0: off).
    pub speckle_window: usize,
    /// Neighbours differing by at most this many pixels belong to one region.
    pub speckle_range: f32,
    /// Median-filter the disparity over 3x3 valid neighbours before the checks.
    pub median: bool,
    /// Fill invalid pixels from the lower (background) of the nearest valid disparities to
    /// their left and right on the row. Off by default: invalid stays invalid.
    pub fill_holes: bool,
}

impl Default for Params {
    fn default() -> Self {
        Self {
            max_disp: 64,
            p1: 7,
            p2: 100,
            p2_min: 17,
            uniqueness: 5,
            lr_max_diff: Some(1),
            speckle_window: 100,
            speckle_range: 1.0,
            median: true,
            fill_holes: false,
        }
    }
}

impl Params {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`StereoError::Params`] naming the bad value.
    pub fn validate(&self) -> Result<(), StereoError> {
        let bad = |m: String| Err(StereoError::Params(m));
        if self.max_disp == 0 || self.max_disp > 256 {
            return bad(format!("max_disp must be 1 to 256, got {}", self.max_disp));
        }
        if self.p1 == 0 || self.p2 < self.p1 || self.p2 > 1000 {
            return bad(format!(
                "penalties need 0 < p1 <= p2 <= 1000, got p1 {} p2 {}",
                self.p1, self.p2
            ));
        }
        if self.p2_min < self.p1 || self.p2_min > self.p2 {
            return bad(format!(
                "p2_min must lie in p1..=p2, got {} (p1 {}, p2 {})",
                self.p2_min, self.p1, self.p2
            ));
        }
        if !(self.speckle_range >= 0.0 && self.speckle_range.is_finite()) {
            return bad(format!(
                "speckle_range must be >= 0, got {}",
                self.speckle_range
            ));
        }
        Ok(())
    }
}

/// Why a disparity cannot be computed.
#[derive(Debug, Clone, PartialEq, Error)]
#[non_exhaustive]
pub enum StereoError {
    /// Image sizes are wrong or differ.
    #[error("image size: {0}")]
    Size(String),
    /// A setting is out of range.
    #[error("matcher settings: {0}")]
    Params(String),
}

/// The disparity lanes stored per pixel: `max_disp` rounded up to one of the compiled widths.
fn lanes_for(max_disp: usize) -> usize {
    [16, 32, 64, 96, 128, 192, 256]
        .into_iter()
        .find(|&l| l >= max_disp)
        .unwrap_or(256)
}

/// The matcher, with its working memory kept between frames (a module calls
/// [`Matcher::compute`] for every frame without allocating once the size is set).
#[derive(Debug)]
pub struct Matcher {
    params: Params,
    /// Disparities stored per pixel: `max_disp` rounded up to 16 lanes.
    lanes: usize,
    width: usize,
    height: usize,
    census_left: Vec<u16>,
    census_right: Vec<u16>,
    volume: sgm::AlignedBuf,
    /// The working memory of the two passes.
    scratch: [sgm::Scratch; 2],
    /// The kernels this CPU runs.
    kernels: sgm::Kernels,
    states: Vec<AtomicU8>,
    raw: Vec<f32>,
    right_disp: Vec<u16>,
    out: Disparity,
}

impl Matcher {
    /// A matcher with these settings.
    ///
    /// # Errors
    /// [`StereoError::Params`] for settings out of range.
    pub fn new(params: Params) -> Result<Self, StereoError> {
        params.validate()?;
        Ok(Self {
            params,
            lanes: lanes_for(params.max_disp),
            width: 0,
            height: 0,
            census_left: Vec::new(),
            census_right: Vec::new(),
            volume: sgm::AlignedBuf::default(),
            scratch: Default::default(),
            kernels: sgm::Kernels::detect(),
            states: Vec::new(),
            raw: Vec::new(),
            right_disp: Vec::new(),
            out: Disparity::default(),
        })
    }

    /// The settings.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// Changes the settings (for example `setNumDisp`); the buffers are resized on the next
    /// frame.
    ///
    /// # Errors
    /// [`StereoError::Params`] for settings out of range (the old ones stay).
    pub fn set_params(&mut self, params: Params) -> Result<(), StereoError> {
        params.validate()?;
        self.params = params;
        self.lanes = lanes_for(params.max_disp);
        self.width = 0;
        Ok(())
    }

    /// The disparity of the left image of a rectified pair.
    ///
    /// # Errors
    /// [`StereoError::Size`] when the images differ in size or are smaller than the census
    /// window (9x7).
    pub fn compute(
        &mut self,
        left: &GrayImage<'_>,
        right: &GrayImage<'_>,
    ) -> Result<&Disparity, StereoError> {
        if (left.width, left.height) != (right.width, right.height) {
            return Err(StereoError::Size(format!(
                "left is {}x{}, right {}x{}",
                left.width, left.height, right.width, right.height
            )));
        }
        if left.width < census::WINDOW_W || left.height < census::WINDOW_H {
            return Err(StereoError::Size(format!(
                "images must be at least {}x{}, got {}x{}",
                census::WINDOW_W,
                census::WINDOW_H,
                left.width,
                left.height
            )));
        }
        self.resize(left.width, left.height);
        let (w, h) = (self.width, self.height);
        let p = self.params;
        rayon::join(
            || census::transform(left, &mut self.census_left),
            || census::transform(right, &mut self.census_right),
        );
        let penalties = sgm::Penalties::new(&p);
        let job = sgm::Job {
            left: &self.census_left,
            right: &self.census_right,
            guide: left.data,
            width: w,
            height: h,
            penalties: &penalties,
            params: &p,
            volume: sgm::SharedRows::new(self.volume.as_mut_slice(), w * self.lanes),
            states: &self.states,
            raw: sgm::SharedRows::new(&mut self.raw, w),
            right_disp: sgm::SharedRows::new(&mut self.right_disp, w),
            kernels: self.kernels,
        };
        match self.lanes {
            16 => sgm::aggregate::<16>(&job, &mut self.scratch),
            32 => sgm::aggregate::<32>(&job, &mut self.scratch),
            64 => sgm::aggregate::<64>(&job, &mut self.scratch),
            96 => sgm::aggregate::<96>(&job, &mut self.scratch),
            128 => sgm::aggregate::<128>(&job, &mut self.scratch),
            192 => sgm::aggregate::<192>(&job, &mut self.scratch),
            _ => sgm::aggregate::<256>(&job, &mut self.scratch),
        }
        let out = &mut self.out;
        out.width = w;
        out.height = h;
        if p.median {
            filter::median3(&self.raw, w, h, &mut out.data);
        } else {
            out.data.clone_from(&self.raw);
        }
        if let Some(max_diff) = p.lr_max_diff {
            select::left_right_check(&mut out.data, &self.right_disp, w, max_diff);
        }
        if p.speckle_window > 0 {
            filter::speckles(&mut out.data, w, h, p.speckle_window, p.speckle_range);
        }
        if p.fill_holes {
            filter::fill_rows(&mut out.data, w);
        }
        Ok(&self.out)
    }

    fn resize(&mut self, width: usize, height: usize) {
        if (width, height) == (self.width, self.height) {
            return;
        }
        self.width = width;
        self.height = height;
        let n = width * height;
        self.census_left.resize(census::PLANES * n, 0);
        self.census_right.resize(census::PLANES * n, 0);
        self.volume.resize(n * self.lanes);
        self.states = (0..height).map(|_| AtomicU8::new(0)).collect();
        self.raw.resize(n, f32::INFINITY);
        self.right_disp.resize(n, 0);
        self.out.data.resize(n, f32::INFINITY);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A random texture and the same seen from the right: shifted by a disparity that grows
    /// along the row, with noise.
    fn stereo_pair(w: usize, h: usize, max_disp: usize, seed: u32) -> (Vec<u8>, Vec<u8>) {
        let mut state = seed;
        let mut next = move || {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            (state >> 24) as u8
        };
        let left: Vec<u8> = (0..w * h).map(|_| next()).collect();
        let right = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                let d = (x * max_disp) / (2 * w);
                left[y * w + (x + d).min(w - 1)].saturating_add(next() % 8)
            })
            .collect();
        (left, right)
    }

    #[test]
    fn the_kernels_agree() {
        // Widths below and above the lanes, padding lanes, every lane count.
        let cases = [
            (40, 9, 16, 5),
            (61, 20, 24, 5),
            (90, 30, 32, 0),
            (123, 17, 64, 5),
            (50, 12, 64, 10),
            (140, 13, 100, 5),
            (300, 9, 256, 5),
            (20, 9, 3, 5),
            (9, 7, 64, 5),
            (33, 8, 200, 0),
        ];
        for (i, (w, h, max_disp, uniqueness)) in cases.into_iter().enumerate() {
            let (l, r) = stereo_pair(w, h, max_disp, i as u32);
            let (l, r) = (
                GrayImage::new(w, h, &l).unwrap(),
                GrayImage::new(w, h, &r).unwrap(),
            );
            let params = Params {
                max_disp,
                uniqueness,
                ..Params::default()
            };
            let mut fast = Matcher::new(params).unwrap();
            let mut portable = Matcher::new(params).unwrap();
            portable.kernels = sgm::Kernels::Portable;
            let a = fast.compute(&l, &r).unwrap().clone();
            let b = portable.compute(&l, &r).unwrap().clone();
            let bits = |d: &[f32]| d.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            let case = format!("{w}x{h}, max_disp {max_disp}");
            assert_eq!(bits(&fast.raw), bits(&portable.raw), "{case}: raw");
            assert_eq!(fast.right_disp, portable.right_disp, "{case}: right");
            assert_eq!(bits(&a.data), bits(&b.data), "{case}: output");
            if w > max_disp {
                assert!(a.valid_fraction() > 0.3, "{case}: {}", a.valid_fraction());
            }
            // A second frame reuses the buffers.
            let a2 = fast.compute(&l, &r).unwrap();
            assert_eq!(bits(&a.data), bits(&a2.data), "{case}: second frame");
        }
    }
}
