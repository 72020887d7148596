//! Appearance models: every pixel is quantised once into a bin of (chromaticity, brightness,
//! texture), and a model is a smoothed histogram over those bins (GrabCut's colour models,
//! with histograms in place of Gaussian mixtures: a look-up per pixel instead of ten
//! Gaussians).
//!
//! Chromaticity is the pair of opponent channels `(R - G) / S` and `(R + G - 2B) / S` with
//! `S = R + G + B`: unchanged when a surface is darker in a shadow, so the table's shadowed
//! part keeps the table's bins apart from their brightness.

/// Levels of the red-green chromaticity.
pub(crate) const NA: usize = 20;
/// Levels of the yellow-blue chromaticity.
pub(crate) const NB: usize = 20;
/// Levels of brightness.
const NI: usize = 5;
/// Levels of texture (local variance).
pub(crate) const NT: usize = 2;
/// Number of bins.
pub(crate) const BINS: usize = NA * NB * NI * NT;

/// Brightness level edges (mean of the channels, 0 to 255).
const I_EDGES: [u16; NI - 1] = [35, 70, 120, 180];

/// The bin of every pixel. `var` is the VAR-LBP map and `var_edge` the variance above which
/// a pixel counts as textured.
pub(crate) fn bins(rgb: &[u8], var: &[f32], var_edge: f32, out: &mut Vec<u16>) {
    out.clear();
    out.extend(rgb.chunks_exact(3).zip(var).map(|(c, &t)| {
        let (r, g, b) = (i32::from(c[0]), i32::from(c[1]), i32::from(c[2]));
        // Dark pixels: chromaticity from a floor on the sum, so noise does not spread them.
        let s = (r + g + b).max(60) as f32;
        let a = (r - g) as f32 / s;
        let y = (r + g - 2 * b) as f32 / s;
        let ai = (((a + 0.8) / 1.6) * NA as f32).clamp(0.0, NA as f32 - 1.0) as usize;
        let yi = (((y + 1.2) / 2.4) * NB as f32).clamp(0.0, NB as f32 - 1.0) as usize;
        let i = ((r + g + b) / 3) as u16;
        let ii = I_EDGES.iter().filter(|&&e| i >= e).count();
        let ti = usize::from(t > var_edge);
        (((ti * NI + ii) * NB + yi) * NA + ai) as u16
    }));
}

/// Number of coarse chromaticity bins (both chromaticities halved).
pub(crate) const COARSE: usize = (NA / 2) * (NB / 2);

/// The coarse chromaticity bin of an appearance bin, `0..COARSE`.
#[inline]
pub(crate) fn coarse(b: u16) -> usize {
    let b = b as usize % (NA * NB);
    let (a, y) = (b % NA, b / NA);
    (y / 2) * (NA / 2) + a / 2
}

/// A histogram over the bins, turned into the cost `-ln p` of each bin.
#[derive(Debug, Clone)]
pub(crate) struct Model {
    counts: Vec<f32>,
    s1: Vec<f32>,
    s2: Vec<f32>,
    /// `-ln p` per bin, after [`Model::finish`].
    pub(crate) cost: Vec<f32>,
}

impl Default for Model {
    fn default() -> Self {
        Self {
            counts: vec![0.0; BINS],
            s1: vec![0.0; BINS],
            s2: vec![0.0; BINS],
            cost: vec![0.0; BINS],
        }
    }
}

impl Model {
    /// Empties the histogram.
    pub(crate) fn clear(&mut self) {
        self.counts.iter_mut().for_each(|c| *c = 0.0);
    }

    /// Makes the counts those of `other`.
    pub(crate) fn assign(&mut self, other: &Model) {
        self.counts.copy_from_slice(&other.counts);
    }

    /// Counts one pixel of bin `b` with weight `wgt`.
    #[inline]
    pub(crate) fn add(&mut self, b: u16, wgt: f32) {
        self.counts[b as usize] += wgt;
    }

    /// Counts one table pixel of bin `b` with weight `wgt`, and the same surface in a
    /// shadow: `shadow * wgt` in each of the two darker brightness levels, textured or not
    /// (a shadow also lowers the variance).
    #[inline]
    pub(crate) fn add_lit(&mut self, b: u16, wgt: f32, shadow: f32) {
        let b = b as usize;
        self.counts[b] += wgt;
        let chroma = b % (NA * NB);
        let i = b / (NA * NB) % NI;
        let k = shadow * wgt / NT as f32;
        for di in 1..=2 {
            if i >= di {
                for t in 0..NT {
                    self.counts[(t * NI + i - di) * NA * NB + chroma] += k;
                }
            }
        }
    }

    /// The total weight counted.
    pub(crate) fn total(&self) -> f32 {
        self.counts.iter().sum()
    }

    /// Adds `k` times the (raw) histogram of `other`.
    pub(crate) fn mix(&mut self, other: &Model, k: f32) {
        for (a, b) in self.counts.iter_mut().zip(&other.counts) {
            *a += k * b;
        }
    }

    /// Smooths the histogram over neighbouring chromaticity and brightness bins, normalises
    /// it, and fills [`Model::cost`] (the counts stay as they are) with `-ln p`, `p` floored at `floor` (a probability).
    pub(crate) fn finish(&mut self, floor: f32) {
        // [1 2 1] along a, then y, then brightness, within each texture level.
        smooth_axis(&self.counts, &mut self.s1, 1, NA);
        smooth_axis(&self.s1, &mut self.s2, NA, NB);
        smooth_axis(&self.s2, &mut self.s1, NA * NB, NI);
        let total: f32 = self.s1.iter().sum();
        let k = if total > 0.0 { 1.0 / total } else { 0.0 };
        for (c, &s) in self.cost.iter_mut().zip(&self.s1) {
            *c = -(s * k).max(floor).ln();
        }
    }
}

/// `[1 2 1] / 4` along the axis of `stride` and length `len` (edges reflect).
fn smooth_axis(src: &[f32], dst: &mut [f32], stride: usize, len: usize) {
    let block = stride * len;
    for (s, d) in src.chunks_exact(block).zip(dst.chunks_exact_mut(block)) {
        for i in 0..len {
            let lo = &s[i.saturating_sub(1) * stride..][..stride];
            let mid = &s[i * stride..][..stride];
            let hi = &s[(i + 1).min(len - 1) * stride..][..stride];
            let out = &mut d[i * stride..][..stride];
            for (((o, &a), &b), &c) in out.iter_mut().zip(lo).zip(mid).zip(hi) {
                *o = 0.25 * a + 0.5 * b + 0.25 * c;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shadow_keeps_its_chromaticity_bin() {
        let rgb = [160u8, 110, 60, 80, 55, 30, 40, 90, 200];
        let var = [0.0f32; 3];
        let mut b = Vec::new();
        bins(&rgb, &var, 10.0, &mut b);
        let chroma = |x: u16| x as usize % (NA * NB);
        assert_eq!(
            chroma(b[0]),
            chroma(b[1]),
            "half the light, same chromaticity"
        );
        assert_ne!(b[0], b[1], "but another brightness");
        assert_ne!(chroma(b[0]), chroma(b[2]));
        let mut m = Model::default();
        m.add(b[0], 10.0);
        m.finish(1e-6);
        assert!(m.cost[b[0] as usize] < m.cost[b[1] as usize]);
        assert!(m.cost[b[1] as usize] < m.cost[b[2] as usize]);
    }
}
