//! Matching cost and semi-global aggregation along 8 paths, with the winner-take-all fused in.
//!
//! The matching cost of left pixel x at disparity d is the Hamming distance of the census
//! words of x and of right pixel x - d. Along a path r the aggregated cost is
//! `L(p, d) = C(p, d) + min(L(p-r, d), L(p-r, d±1) + P1, min_k L(p-r, k) + P2) - min_k L(p-r, k)`
//! (Hirschmüller 2008), P2 lowered across intensity edges.
//!
//! Two passes run at once on two threads: the downward pass (rows top to bottom, the paths
//! from the left, upper left, above and upper right) and the upward pass (rows bottom to
//! top, the paths from the right, lower right, below and lower left). Each computes, row by
//! row, the sum of its four paths. Of the two sums of a row, the one finished first is
//! parked in the shared volume; the pass that finishes the row second adds it to its own
//! and picks the winners of the row at once. Only one u16 volume is written and read once,
//! and the costs are computed on the fly from the census words instead of being stored.

use std::sync::atomic::{AtomicU8, Ordering};

use multiversion::multiversion;

use crate::Params;
use crate::select::{RowOutput, select_row};

/// A value no path cost reaches, at both ends of the disparity axis.
const BIG: u16 = 0x3fff;
/// The cost of a disparity that leaves the right image.
const OUTSIDE: u8 = 40;
/// The cost of the padding lanes past `max_disp`: never the winner.
const PADDING: u8 = 62;

/// Row states of the shared volume.
const FREE: u8 = 0;
const CLAIMED: u8 = 1;
const PARKED: u8 = 2;

/// P1, and P2 as a function of the intensity step between a pixel and its predecessor.
#[derive(Debug, Clone)]
pub struct Penalties {
    p1: u16,
    p2_of_step: [u16; 256],
}

impl Penalties {
    /// From the matcher settings: `P2 = max(p2_min, p2 / (1 + step / 8))`.
    pub fn new(p: &Params) -> Self {
        let mut p2_of_step = [0; 256];
        for (step, v) in p2_of_step.iter_mut().enumerate() {
            let lowered = f32::from(p.p2) / (1.0 + step as f32 / 8.0);
            *v = (lowered.round() as u16).max(p.p2_min);
        }
        Self {
            p1: p.p1,
            p2_of_step,
        }
    }
}

/// Rows of a buffer that two threads write, each row by one thread only.
pub struct SharedRows<'a, T> {
    ptr: *mut T,
    row_len: usize,
    rows: usize,
    _borrow: std::marker::PhantomData<&'a mut [T]>,
}

// SAFETY: the rows are handed out to one thread at a time (the row-state protocol of
// `aggregate`, or disjoint row sets), so sharing the pointer is sound for Send data.
unsafe impl<T: Send> Sync for SharedRows<'_, T> {}

impl<'a, T> SharedRows<'a, T> {
    /// Wraps `data` (`rows * row_len` elements).
    pub fn new(data: &'a mut [T], row_len: usize) -> Self {
        Self {
            ptr: data.as_mut_ptr(),
            row_len,
            rows: data.len() / row_len,
            _borrow: std::marker::PhantomData,
        }
    }

    /// Row `y`, mutably.
    ///
    /// # Safety
    /// No other reference to row `y` may be alive while the returned one is.
    #[allow(clippy::mut_from_ref)]
    unsafe fn row(&self, y: usize) -> &mut [T] {
        assert!(y < self.rows);
        // SAFETY: in bounds (checked above); exclusive per the caller's contract.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.add(y * self.row_len), self.row_len) }
    }
}

/// Everything both passes read, and the outputs.
pub struct Job<'a> {
    /// Census words of the left image.
    pub left: &'a [u64],
    /// Census words of the right image.
    pub right: &'a [u64],
    /// The left image (its intensity steps lower P2).
    pub guide: &'a [u8],
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Penalties.
    pub penalties: &'a Penalties,
    /// Settings (max_disp, uniqueness).
    pub params: &'a Params,
    /// The parking volume (`width * L` u16 per row).
    pub volume: SharedRows<'a, u16>,
    /// Per row: FREE, CLAIMED or PARKED.
    pub states: &'a [AtomicU8],
    /// Sub-pixel left disparities (`width` per row).
    pub raw: SharedRows<'a, f32>,
    /// Integer right disparities (`width` per row).
    pub right_disp: SharedRows<'a, u16>,
}

/// Runs both passes (on two threads when rayon has them) with `L` disparity lanes.
pub fn aggregate<const L: usize>(job: &Job<'_>) {
    for s in job.states {
        s.store(FREE, Ordering::Relaxed);
    }
    rayon::join(|| pass::<L>(job, true), || pass::<L>(job, false));
}

#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl+avx512vpopcntdq",
    "x86_64+avx2+fma+popcnt",
    "x86_64+sse4.2+popcnt"
))]
fn pass<const L: usize>(job: &Job<'_>, down: bool) {
    let (w, h) = (job.width, job.height);
    let slot = L + 2;
    let row_len = (w + 2) * slot;
    // Per path from the previous row (predecessor column x-1, x, x+1), one slot per column
    // plus an empty one on each side; the first and last lane of every slot are BIG.
    let mut prev = vec![0u16; 3 * row_len];
    let mut cur = vec![0u16; 3 * row_len];
    let mut prev_min = vec![0u16; 3 * (w + 2)];
    let mut cur_min = vec![0u16; 3 * (w + 2)];
    let mut side = [vec![0u16; slot], vec![0u16; slot]];
    let [side_a, side_b] = &mut side;
    for buf in [&mut prev, &mut cur, side_a, side_b] {
        for s in buf.chunks_exact_mut(slot) {
            s[0] = BIG;
            s[slot - 1] = BIG;
        }
    }
    let mut sums = vec![0u16; w * L];
    let mut reversed = vec![0u64; w + L];
    let mut cost = [0u8; L];
    let mut out = RowOutput::new(w, L, job.params.max_disp);
    let p1 = job.penalties.p1;
    let max_disp = job.params.max_disp;
    for step in 0..h {
        let y = if down { step } else { h - 1 - step };
        let py = if down { y.wrapping_sub(1) } else { y + 1 };
        let g = &job.guide[y * w..(y + 1) * w];
        let gp = (py < h).then(|| &job.guide[py * w..(py + 1) * w]);
        let cl = &job.left[y * w..(y + 1) * w];
        // The right row reversed: right pixels x, x-1, x-2, ... are contiguous.
        reversed.clear();
        reversed.extend(job.right[y * w..(y + 1) * w].iter().rev());
        reversed.resize(w + L, 0);
        side[0][1..slot - 1].fill(0);
        let mut side_min = 0u16;
        for i in 0..w {
            let x = if down { i } else { w - 1 - i };
            // Matching costs of pixel x.
            let window = &reversed[w - 1 - x..w - 1 - x + L];
            let l = cl[x];
            for (c, &r) in cost.iter_mut().zip(window) {
                *c = (l ^ r).count_ones() as u8;
            }
            if x + 1 < max_disp {
                cost[x + 1..max_disp].fill(OUTSIDE);
            }
            if max_disp < L {
                cost[max_disp..].fill(PADDING);
            }
            let gx = g[x];
            let side_step = if i == 0 {
                0
            } else if down {
                gx.abs_diff(g[x - 1])
            } else {
                gx.abs_diff(g[x + 1])
            };
            // Predecessor slots in the previous row: columns x-1, x, x+1 are slots x..x+2.
            let pstep = |from: usize| match gp {
                Some(gp) if (1..=w).contains(&from) => gx.abs_diff(gp[from - 1]),
                _ => 0,
            };
            let p2 = |s: u8| job.penalties.p2_of_step[usize::from(s)];
            let (side_prev, side_next) = {
                let (a, b) = side.split_at_mut(1);
                (&a[0][..], &mut b[0][..])
            };
            let (c0, rest) = cur.split_at_mut(row_len);
            let (c1, c2) = rest.split_at_mut(row_len);
            let at = (x + 1) * slot;
            let mins = four_paths::<L>(
                &cost,
                [
                    Path {
                        prev_min: side_min,
                        p2: p2(side_step),
                    },
                    Path {
                        prev_min: prev_min[x],
                        p2: p2(pstep(x)),
                    },
                    Path {
                        prev_min: prev_min[w + 2 + x + 1],
                        p2: p2(pstep(x + 1)),
                    },
                    Path {
                        prev_min: prev_min[2 * (w + 2) + x + 2],
                        p2: p2(pstep(x + 2)),
                    },
                ],
                p1,
                &side_prev[..slot],
                &prev[x * slot..(x + 1) * slot],
                &prev[row_len + (x + 1) * slot..row_len + (x + 2) * slot],
                &prev[2 * row_len + (x + 2) * slot..2 * row_len + (x + 3) * slot],
                &mut side_next[..slot],
                &mut c0[at..at + slot],
                &mut c1[at..at + slot],
                &mut c2[at..at + slot],
                &mut sums[x * L..(x + 1) * L],
            );
            side.swap(0, 1);
            side_min = mins[0];
            cur_min[x + 1] = mins[1];
            cur_min[w + 2 + x + 1] = mins[2];
            cur_min[2 * (w + 2) + x + 1] = mins[3];
        }
        std::mem::swap(&mut prev, &mut cur);
        std::mem::swap(&mut prev_min, &mut cur_min);
        finish_row::<L>(job, y, &mut sums, &mut out);
    }
}

/// Parks the row's sums in the shared volume, or, if the other pass parked its own already,
/// adds them and picks the row's winners.
#[inline(always)]
fn finish_row<const L: usize>(job: &Job<'_>, y: usize, sums: &mut [u16], out: &mut RowOutput) {
    let state = &job.states[y];
    if state
        .compare_exchange(FREE, CLAIMED, Ordering::AcqRel, Ordering::Acquire)
        .is_ok()
    {
        // SAFETY: this thread claimed row y; the other pass reads it only after PARKED.
        let parked = unsafe { job.volume.row(y) };
        parked.copy_from_slice(sums);
        state.store(PARKED, Ordering::Release);
        return;
    }
    // The other pass claimed the row: it is copying (bounded work), wait for it.
    while state.load(Ordering::Acquire) != PARKED {
        std::hint::spin_loop();
    }
    // SAFETY: the other pass wrote row y and will not touch it again; this thread is the only
    // one to read it now.
    let parked = unsafe { job.volume.row(y) };
    add_rows(sums, parked);
    select_row::<L>(sums, job.width, job.params, out);
    // SAFETY: only the pass that completes row y second writes its outputs, once.
    unsafe {
        job.raw.row(y).copy_from_slice(&out.raw);
        job.right_disp.row(y).copy_from_slice(&out.right);
    }
}

#[inline(always)]
fn add_rows(sums: &mut [u16], other: &[u16]) {
    for (s, &o) in sums.iter_mut().zip(other) {
        *s += o;
    }
}

/// One path's predecessor: the minimum of its costs, and the P2 of the step.
struct Path {
    prev_min: u16,
    p2: u16,
}

/// One step of four paths at a pixel: from each path's predecessor costs (`prev*`, `L + 2`
/// lanes with BIG at both ends) writes its new costs into `next*` (same layout) and their
/// sum into `sum`; returns the four new minima. Every slice is its own argument, so the
/// compiler knows they do not overlap and vectorises the loop without run-time checks.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn four_paths<const L: usize>(
    cost: &[u8; L],
    paths: [Path; 4],
    p1: u16,
    prev0: &[u16],
    prev1: &[u16],
    prev2: &[u16],
    prev3: &[u16],
    next0: &mut [u16],
    next1: &mut [u16],
    next2: &mut [u16],
    next3: &mut [u16],
    sum: &mut [u16],
) -> [u16; 4] {
    let (prev0, prev1, prev2, prev3) = (
        &prev0[..L + 2],
        &prev1[..L + 2],
        &prev2[..L + 2],
        &prev3[..L + 2],
    );
    let pm = paths.each_ref().map(|p| p.prev_min);
    let jump = paths.each_ref().map(|p| p.prev_min + p.p2);
    let step = |p: &[u16], k: usize, i: usize, c: u16| -> u16 {
        let best = p[i + 1].min(p[i] + p1).min(p[i + 2] + p1).min(jump[k]);
        c + best - pm[k]
    };
    // The results go to local arrays first: the compiler then knows they overlap nothing and
    // vectorises without run-time overlap checks; copying them out is cheap.
    let mut new = [[0u16; L]; 4];
    let mut total = [0u16; L];
    let mut mins = [u16::MAX; 4];
    for i in 0..L {
        let c = u16::from(cost[i]);
        let v = [
            step(prev0, 0, i, c),
            step(prev1, 1, i, c),
            step(prev2, 2, i, c),
            step(prev3, 3, i, c),
        ];
        for k in 0..4 {
            new[k][i] = v[k];
            mins[k] = mins[k].min(v[k]);
        }
        total[i] = v[0] + v[1] + v[2] + v[3];
    }
    next0[1..L + 1].copy_from_slice(&new[0]);
    next1[1..L + 1].copy_from_slice(&new[1]);
    next2[1..L + 1].copy_from_slice(&new[2]);
    next3[1..L + 1].copy_from_slice(&new[3]);
    sum[..L].copy_from_slice(&total);
    mins
}
