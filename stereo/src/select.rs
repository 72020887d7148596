//! Winner-take-all over the aggregated costs of a row: uniqueness, sub-pixel refinement and
//! the right image's disparity; and the left-right consistency check.

use rayon::prelude::*;

use crate::Params;

/// `right_disp` of a right pixel that no left pixel reaches.
const NO_MATCH: u16 = u16::MAX;

/// The winners of one row, and the working memory to find them.
pub struct RowOutput {
    /// Sub-pixel left disparities, `INFINITY` where not unique.
    pub raw: Vec<f32>,
    /// Integer right disparities ([`NO_MATCH`] where no left pixel reaches).
    pub right: Vec<u16>,
    /// Per right pixel, reversed, the cheapest `(cost << 8) | d` seen.
    reversed: Vec<u32>,
    /// Per lane: 0 for the searched disparities, all ones for the padding lanes.
    mask: Vec<u32>,
}

impl RowOutput {
    /// Buffers for rows of `w` pixels, `lanes` disparity lanes of which `max_disp` are used.
    pub fn new(w: usize, lanes: usize, max_disp: usize) -> Self {
        Self {
            raw: vec![f32::INFINITY; w],
            right: vec![NO_MATCH; w],
            reversed: vec![u32::MAX; w + lanes],
            mask: (0..lanes)
                .map(|d| if d < max_disp { 0 } else { u32::MAX })
                .collect(),
        }
    }
}

/// Picks the winners of a row from its aggregated costs (`L` lanes per pixel, the first
/// `params.max_disp` searched).
#[inline(always)]
pub fn select_row<const L: usize>(sums: &[u16], w: usize, params: &Params, out: &mut RowOutput) {
    let n = params.max_disp;
    let uniq = u32::from(params.uniqueness);
    out.reversed.fill(u32::MAX);
    let mask = &out.mask[..L];
    let mut keys = [0u32; L];
    for x in 0..w {
        let s = &sums[x * L..x * L + L];
        // Keys (cost, d), padding lanes all ones: their minimum is the best disparity, the
        // smallest on ties.
        let mut best_key = u32::MAX;
        for (d, ((k, &c), &m)) in keys.iter_mut().zip(s).zip(mask).enumerate() {
            *k = ((u32::from(c) << 8) | d as u32) | m;
            best_key = best_key.min(*k);
        }
        let best = (best_key & 0xff) as usize;
        let best_cost = best_key >> 8;
        // The right image's disparity: right pixel x - d keeps its cheapest key.
        let start = w - 1 - x;
        min_into::<L>(&mut out.reversed[start..start + L], &keys);
        // Uniqueness: every disparity more than one away must cost more than the margin.
        let unique = uniq == 0 || {
            keys[best.saturating_sub(1)..(best + 2).min(L)].fill(u32::MAX);
            let second = keys.iter().copied().min().unwrap_or(u32::MAX) >> 8;
            second * 100 > best_cost * (100 + uniq)
        };
        out.raw[x] = if !unique {
            f32::INFINITY
        } else if best == 0 || best + 1 >= n {
            best as f32
        } else {
            let (l, c, r) = (
                f32::from(s[best - 1]),
                f32::from(s[best]),
                f32::from(s[best + 1]),
            );
            let denom = l - 2.0 * c + r;
            let offset = if denom > 0.0 {
                (l - r) / (2.0 * denom)
            } else {
                0.0
            };
            best as f32 + offset.clamp(-0.5, 0.5)
        };
    }
    for (xr, r) in out.right.iter_mut().enumerate() {
        let key = out.reversed[w - 1 - xr];
        *r = if key == u32::MAX {
            NO_MATCH
        } else {
            (key & 0xff) as u16
        };
    }
}

/// `dst[i] = min(dst[i], src[i])`; separate arguments, so the compiler knows they do not
/// overlap.
#[inline(always)]
fn min_into<const L: usize>(dst: &mut [u32], src: &[u32; L]) {
    let dst = &mut dst[..L];
    for i in 0..L {
        dst[i] = dst[i].min(src[i]);
    }
}

/// Invalidates the left disparities whose right pixel disagrees by more than `max_diff`.
pub fn left_right_check(disp: &mut [f32], right_disp: &[u16], w: usize, max_diff: u16) {
    disp.par_chunks_mut(w)
        .zip(right_disp.par_chunks(w))
        .for_each(|(row, right)| {
            for (x, d) in row.iter_mut().enumerate() {
                if !d.is_finite() {
                    continue;
                }
                let di = d.round() as usize;
                let agrees = x
                    .checked_sub(di)
                    .map(|xr| right[xr])
                    .is_some_and(|r| r != NO_MATCH && r.abs_diff(di as u16) <= max_diff);
                if !agrees {
                    *d = f32::INFINITY;
                }
            }
        });
}
