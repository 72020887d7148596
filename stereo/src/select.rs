//! Winner-take-all over the aggregated costs of a row: uniqueness, sub-pixel refinement and
//! the right image's disparity; and the left-right consistency check.

use rayon::prelude::*;

use crate::Params;

/// `right_disp` of a right pixel that no left pixel reaches.
pub const NO_MATCH: u16 = u16::MAX;

/// The winners of one row, and the working memory to find them.
pub struct RowOutput {
    /// Sub-pixel left disparities, `INFINITY` where not unique.
    pub raw: Vec<f32>,
    /// Integer right disparities ([`NO_MATCH`] where no left pixel reaches).
    pub right: Vec<u16>,
    /// The winners before the sub-pixel step.
    pub winners: Winners,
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
            winners: Winners {
                best: vec![0; w],
                costs: std::array::from_fn(|_| vec![0; w]),
                unique: vec![false; w],
            },
            reversed: vec![u32::MAX; w + lanes],
            mask: (0..lanes)
                .map(|d| if d < max_disp { 0 } else { u32::MAX })
                .collect(),
        }
    }
}

/// The winners of the pixels of a row, before the sub-pixel step.
pub struct Winners {
    /// The disparity of the least aggregated cost (the smallest on ties).
    pub best: Vec<u16>,
    /// The aggregated costs at `best - 1`, `best`, `best + 1` (the lanes clamped to the
    /// vector, the values are unused at the ends).
    pub costs: [Vec<u16>; 3],
    /// Whether every disparity more than one away costs more than the uniqueness margin.
    pub unique: Vec<bool>,
}

/// The sub-pixel disparities of the winners: the vertex of the parabola through the costs
/// around the winner (within half a pixel), the winner itself at the ends of the search range,
/// `INFINITY` where not unique.
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl",
    "x86_64+avx2+fma",
    "x86_64+sse4.2"
))]
pub fn refine(winners: &Winners, max_disp: usize, raw: &mut [f32]) {
    let [l, c, r] = &winners.costs;
    let n = raw.len();
    let (best, unique) = (&winners.best[..n], &winners.unique[..n]);
    let (l, c, r) = (&l[..n], &c[..n], &r[..n]);
    // Computed for every pixel and selected, so that the loop vectorises.
    for x in 0..n {
        let (l, c, r) = (f32::from(l[x]), f32::from(c[x]), f32::from(r[x]));
        let denom = l - 2.0 * c + r;
        let offset = ((l - r) / (2.0 * denom)).clamp(-0.5, 0.5);
        let offset = if denom > 0.0 { offset } else { 0.0 };
        let b = best[x];
        let edge = b == 0 || usize::from(b) + 1 >= max_disp;
        let refined = if edge {
            f32::from(b)
        } else {
            f32::from(b) + offset
        };
        raw[x] = if unique[x] { refined } else { f32::INFINITY };
    }
}

/// Picks the winners of a row from its aggregated costs, the sums of the two passes `sums`
/// and `parked` (`L` lanes per pixel, the first `params.max_disp` searched); `sums` is
/// overwritten with the total.
#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl",
    "x86_64+avx2+fma",
    "x86_64+sse4.2"
))]
pub fn select_row<const L: usize>(
    sums: &mut [u16],
    parked: &[u16],
    params: &Params,
    out: &mut RowOutput,
) {
    for (s, &o) in sums.iter_mut().zip(parked) {
        *s += o;
    }
    let sums = &*sums;
    let w = out.raw.len();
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
        let win = &mut out.winners;
        win.best[x] = best as u16;
        win.unique[x] = unique;
        for (k, costs) in win.costs.iter_mut().enumerate() {
            costs[x] = s[(best + k).saturating_sub(1).min(L - 1)];
        }
    }
    refine(&out.winners, n, &mut out.raw);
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
        .for_each(|(row, right)| check_row(row, right, max_diff));
}

#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl",
    "x86_64+avx2+fma",
    "x86_64+sse4.2"
))]
fn check_row(row: &mut [f32], right: &[u16], max_diff: u16) {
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
}
