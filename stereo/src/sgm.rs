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
//! row, the sum of its four paths. The pass that starts a row first claims it and writes its
//! sums straight into the shared volume; the other one, when it reaches the row, adds them to
//! its own and picks the winners of the row at once. Only one u16 volume is written and read
//! once, and the costs are computed on the fly from the census words instead of being stored.
//!
//! A row of a pass is one call of a row kernel ([`RowJob`]): the portable one here, or the
//! AVX-512 one of [`crate::avx512`] where the CPU has it.

use std::sync::atomic::{AtomicU8, Ordering};

use multiversion::multiversion;

use crate::Params;
use crate::census::PLANES;
use crate::select::RowOutput;

/// A value no path cost reaches, at both ends of the disparity axis.
pub const BIG: u16 = 0x3fff;
/// The cost of a disparity that leaves the right image.
pub const OUTSIDE: u16 = 40;
/// The cost of the padding lanes past `max_disp`: never the winner.
pub const PADDING: u16 = 62;
/// Lanes before the costs of a slot of the path buffers; the last of them is `BIG`, and so is
/// the first, the upper guard of the slot before. A multiple of 32, so that with `L` a
/// multiple of 32 every slot starts on a 64-byte boundary.
pub const GUARD: usize = 32;
/// The most disparity lanes.
pub const MAX_LANES: usize = 256;

/// Row states of the shared volume.
const FREE: u8 = 0;
const CLAIMED: u8 = 1;
const PARKED: u8 = 2;

/// P1, and P2 as a function of the intensity step between a pixel and its predecessor.
#[derive(Debug, Clone)]
pub struct Penalties {
    p1: u16,
    /// P2 of each step, twice in a u32 (see [`pair`]).
    p2_of_step: [u32; 256],
}

impl Penalties {
    /// From the matcher settings: `P2 = max(p2_min, p2 / (1 + step / 8))`.
    pub fn new(p: &Params) -> Self {
        let mut p2_of_step = [0; 256];
        for (step, v) in p2_of_step.iter_mut().enumerate() {
            let lowered = f32::from(p.p2) / (1.0 + step as f32 / 8.0);
            *v = pair((lowered.round() as u16).max(p.p2_min));
        }
        Self {
            p1: p.p1,
            p2_of_step,
        }
    }

    /// P2 of an intensity step (twice in a u32).
    fn p2(&self, step: u8) -> u32 {
        self.p2_of_step[usize::from(step)]
    }
}

/// A u16 buffer whose slice starts on a 64-byte boundary (for whole-vector loads and
/// stores), kept between frames.
#[derive(Debug, Default)]
pub struct AlignedBuf {
    data: Vec<u16>,
    offset: usize,
    len: usize,
}

impl AlignedBuf {
    /// Makes the buffer `len` long (contents unspecified).
    pub fn resize(&mut self, len: usize) {
        if len + 32 > self.data.len() {
            self.data = vec![0; len + 32];
        }
        self.offset = self.data.as_ptr().align_offset(64).min(32);
        self.len = len;
    }

    /// The buffer.
    pub fn as_slice(&self) -> &[u16] {
        &self.data[self.offset..self.offset + self.len]
    }

    /// The buffer, mutably.
    pub fn as_mut_slice(&mut self) -> &mut [u16] {
        &mut self.data[self.offset..self.offset + self.len]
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
    /// Census words of the left image (the layout of [`crate::census`]).
    pub left: &'a [u16],
    /// Census words of the right image.
    pub right: &'a [u16],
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
    /// The kernels to run.
    pub kernels: Kernels,
}

/// Both halves of a u32 hold `v`: the scalars of the row kernels are stored so, so that a
/// vector kernel broadcasts one with a plain load.
pub fn pair(v: u16) -> u32 {
    u32::from(v) * 0x1_0001
}

/// One row of one pass for a row kernel.
///
/// The path buffers `prev` (the previous row's costs) and `cur` (this row's) hold, for each of
/// the three paths from the previous row, `width + 2` slots of [`slot_len`] lanes, one per
/// column and an empty one on each side: slot `x + 1` holds column `x`, its `L` costs at
/// offset [`GUARD`] with `BIG` just before and after them. The minima of `cur`'s slots go to
/// `cur_min` (`3 * (width + 2)`, same slot numbers). The scalars are [`pair`]s.
pub struct RowJob<'a> {
    /// The direction: left to right (the downward pass) or right to left.
    pub down: bool,
    /// Image width.
    pub width: usize,
    /// Disparities searched.
    pub max_disp: usize,
    /// P1.
    pub p1: u16,
    /// The right image's census row, each plane reversed (right pixel x at `width - 1 - x`)
    /// and followed by `L` zeros: `PLANES * (width + L)`.
    pub right_rev: &'a [u16],
    /// The left image's census row: `PLANES * width` pairs.
    pub left: &'a [u32],
    /// P2 of the three paths from the previous row (predecessor columns x - 1, x, x + 1), then
    /// of the path along the row: `4 * width`, path `k` of column `x` at `k * width + x`.
    pub p2: &'a [u32],
    /// The previous row's path costs.
    pub prev: &'a [u16],
    /// The previous row's path minima.
    pub prev_min: &'a [u32],
    /// This row's path costs.
    pub cur: &'a mut [u16],
    /// This row's path minima.
    pub cur_min: &'a mut [u32],
    /// The sums of the four paths, `L` per column.
    pub sums: &'a mut [u16],
    /// Whether `sums` is read only much later (the volume): a vector kernel then stores it
    /// around the caches, and `sums` must start on a 64-byte boundary. (Only the AVX-512
    /// kernels stream.)
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    pub stream: bool,
}

/// The lanes of one slot of the path buffers.
pub const fn slot_len(lanes: usize) -> usize {
    lanes + GUARD
}

/// The lanes of one path's row in the path buffers.
pub const fn path_len(width: usize, lanes: usize) -> usize {
    (width + 2) * slot_len(lanes) + GUARD
}

/// The working memory of one pass, kept between frames.
#[derive(Debug, Default)]
pub struct Scratch {
    prev: AlignedBuf,
    cur: AlignedBuf,
    prev_min: Vec<u32>,
    cur_min: Vec<u32>,
    sums: AlignedBuf,
    right_rev: Vec<u16>,
    left: Vec<u32>,
    steps: Vec<u8>,
    p2: Vec<u32>,
}

impl Scratch {
    /// Sizes and clears the buffers for a frame of width `w` with `lanes` lanes.
    fn prepare(&mut self, w: usize, lanes: usize) {
        let plen = path_len(w, lanes);
        let slot = slot_len(lanes);
        for buf in [&mut self.prev, &mut self.cur] {
            buf.resize(3 * plen);
            let b = buf.as_mut_slice();
            b.fill(0);
            for path in b.chunks_exact_mut(plen) {
                for s in 0..w + 3 {
                    path[s * slot] = BIG;
                    if s < w + 2 {
                        path[s * slot + GUARD - 1] = BIG;
                    }
                }
            }
        }
        for m in [&mut self.prev_min, &mut self.cur_min] {
            m.clear();
            m.resize(3 * (w + 2), 0);
        }
        self.sums.resize(w * lanes);
        self.right_rev.clear();
        self.right_rev.resize(PLANES * (w + lanes), 0);
        self.left.clear();
        self.left.resize(PLANES * w, 0);
        self.steps.clear();
        self.steps.resize(4 * w, 0);
        self.p2.clear();
        self.p2.resize(4 * w, 0);
    }
}

/// Runs both passes (on two threads when rayon has them) with `L` disparity lanes.
pub fn aggregate<const L: usize>(job: &Job<'_>, scratch: &mut [Scratch; 2]) {
    for s in job.states {
        s.store(FREE, Ordering::Relaxed);
    }
    let [down, up] = scratch;
    rayon::join(|| pass::<L>(job, true, down), || pass::<L>(job, false, up));
}

/// The kernels this CPU runs: chosen once per matcher.
#[derive(Debug, Clone, Copy)]
pub enum Kernels {
    /// Portable Rust, compiled for several instruction sets (`multiversion`).
    Portable,
    /// Hand-written AVX-512 kernels (for `L` a multiple of 32, else the portable ones).
    #[cfg(target_arch = "x86_64")]
    Avx512(crate::avx512::Avx512),
}

impl Kernels {
    /// The fastest kernels this CPU runs.
    pub fn detect() -> Self {
        #[cfg(target_arch = "x86_64")]
        if let Some(k) = crate::avx512::Avx512::detect() {
            return Self::Avx512(k);
        }
        Self::Portable
    }

    fn row<const L: usize>(self, r: &mut RowJob<'_>) {
        match self {
            #[cfg(target_arch = "x86_64")]
            Self::Avx512(k) if L.is_multiple_of(32) => k.row::<L>(r),
            _ => row_portable::<L>(r),
        }
    }

    fn select<const L: usize>(
        self,
        sums: &mut [u16],
        parked: &[u16],
        params: &Params,
        out: &mut RowOutput,
    ) {
        match self {
            #[cfg(target_arch = "x86_64")]
            Self::Avx512(k) if L.is_multiple_of(32) => k.select::<L>(sums, parked, params, out),
            _ => crate::select::select_row::<L>(sums, parked, params, out),
        }
    }
}

fn pass<const L: usize>(job: &Job<'_>, down: bool, scratch: &mut Scratch) {
    let (w, h) = (job.width, job.height);
    scratch.prepare(w, L);
    let kernels = job.kernels;
    let mut out = RowOutput::new(w, L, job.params.max_disp);
    let rlen = w + L;
    for step in 0..h {
        let y = if down { step } else { h - 1 - step };
        let py = if down { y.wrapping_sub(1) } else { y + 1 };
        let g = &job.guide[y * w..(y + 1) * w];
        let gp = (py < h).then(|| &job.guide[py * w..(py + 1) * w]);
        let left = &job.left[y * PLANES * w..(y + 1) * PLANES * w];
        let right = &job.right[y * PLANES * w..(y + 1) * PLANES * w];
        for (rev, plane) in scratch
            .right_rev
            .chunks_exact_mut(rlen)
            .zip(right.chunks_exact(w))
        {
            for (r, &v) in rev[..w].iter_mut().zip(plane.iter().rev()) {
                *r = v;
            }
        }
        for (d, &s) in scratch.left.iter_mut().zip(left) {
            *d = pair(s);
        }
        row_penalties(
            job.penalties,
            g,
            gp,
            down,
            &mut scratch.steps,
            &mut scratch.p2,
        );
        // The first pass to reach the row writes its sums straight into the volume.
        let state = &job.states[y];
        let claimed = state
            .compare_exchange(FREE, CLAIMED, Ordering::AcqRel, Ordering::Acquire)
            .is_ok();
        let sums = if claimed {
            // SAFETY: this thread claimed row y; the other pass reads it only after PARKED.
            unsafe { job.volume.row(y) }
        } else {
            scratch.sums.as_mut_slice()
        };
        kernels.row::<L>(&mut RowJob {
            down,
            width: w,
            max_disp: job.params.max_disp,
            p1: job.penalties.p1,
            right_rev: &scratch.right_rev,
            left: &scratch.left,
            p2: &scratch.p2,
            prev: scratch.prev.as_slice(),
            prev_min: &scratch.prev_min,
            cur: scratch.cur.as_mut_slice(),
            cur_min: &mut scratch.cur_min,
            sums,
            stream: claimed,
        });
        std::mem::swap(&mut scratch.prev, &mut scratch.cur);
        std::mem::swap(&mut scratch.prev_min, &mut scratch.cur_min);
        if claimed {
            state.store(PARKED, Ordering::Release);
        } else {
            // The other pass claimed the row: it is at most one row of work away, wait (and
            // let it run, should it share this thread's core).
            let mut spins = 0u32;
            while state.load(Ordering::Acquire) != PARKED {
                if spins < 1 << 16 {
                    std::hint::spin_loop();
                    spins += 1;
                } else {
                    std::thread::yield_now();
                }
            }
            // SAFETY: the other pass wrote row y and will not touch it again; this thread is
            // the only one to read it now.
            let parked = unsafe { job.volume.row(y) };
            kernels.select::<L>(scratch.sums.as_mut_slice(), parked, job.params, &mut out);
            // SAFETY: only the pass that completes row y second writes its outputs, once.
            unsafe {
                job.raw.row(y).copy_from_slice(&out.raw);
                job.right_disp.row(y).copy_from_slice(&out.right);
            }
        }
    }
}

/// The P2 of every column of row `g` (previous row `gp`, none for the first row) for
/// [`RowJob::p2`]; the path along the row comes from the left when `down`, else from the right.
/// `steps` is working memory (`4 * width`).
#[multiversion(targets("x86_64+avx512f+avx512bw+avx512vl", "x86_64+avx2+fma", "x86_64+sse4.2"))]
fn row_penalties(
    pen: &Penalties,
    g: &[u8],
    gp: Option<&[u8]>,
    down: bool,
    steps: &mut [u8],
    out: &mut [u32],
) {
    let w = g.len();
    // The intensity steps to the predecessors, 0 where there is none.
    let step = |out: &mut [u8], a: &[u8], b: &[u8]| {
        for (s, (&a, &b)) in out.iter_mut().zip(a.iter().zip(b)) {
            *s = a.abs_diff(b);
        }
    };
    steps.fill(0);
    let (vertical, side) = steps.split_at_mut(3 * w);
    if let Some(gp) = gp {
        let (from_left, rest) = vertical.split_at_mut(w);
        let (above, from_right) = rest.split_at_mut(w);
        step(&mut from_left[1..], &g[1..], gp);
        step(above, g, gp);
        step(from_right, g, &gp[1..]);
    }
    if down {
        step(&mut side[1..], &g[1..], g);
    } else {
        step(side, g, &g[1..]);
    }
    for (p, &s) in out.iter_mut().zip(&*steps) {
        *p = pen.p2(s);
    }
}

/// The portable row kernel: per pixel, the costs, then the four paths over all lanes.
#[multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl+avx512bitalg",
    "x86_64+avx2+fma+popcnt",
    "x86_64+sse4.2+popcnt"
))]
fn row_portable<const L: usize>(r: &mut RowJob<'_>) {
    let w = r.width;
    let slot = slot_len(L);
    let plen = path_len(w, L);
    let rlen = w + L;
    // The path along the row: the previous pixel's costs with BIG on both sides.
    let mut side = [[0u16; MAX_LANES + 2]; 2];
    for s in &mut side {
        s[0] = BIG;
        s[L + 1] = BIG;
    }
    let mut side_min = 0u16;
    let mut cost = [0u16; L];
    let (c0, rest) = r.cur.split_at_mut(plen);
    let (c1, c2) = rest.split_at_mut(plen);
    let (m0, rest) = r.cur_min.split_at_mut(w + 2);
    let (m1, m2) = rest.split_at_mut(w + 2);
    for i in 0..w {
        let x = if r.down { i } else { w - 1 - i };
        let start = w - 1 - x;
        // Plane by plane, each loop over the lanes (one plane per loop vectorises).
        cost.fill(0);
        for p in 0..PLANES {
            let l = r.left[p * w + x] as u16;
            let plane = &r.right_rev[p * rlen + start..p * rlen + start + L];
            for (c, &v) in cost.iter_mut().zip(plane) {
                *c += (l ^ v).count_ones() as u16;
            }
        }
        if x + 1 < r.max_disp {
            cost[x + 1..r.max_disp].fill(OUTSIDE);
        }
        if r.max_disp < L {
            cost[r.max_disp..].fill(PADDING);
        }
        // The previous pixel's costs in one buffer, this one's into the other (i even: 0, 1).
        let (a, b) = side.split_at_mut(1);
        let (side_prev, side_next) = if i % 2 == 0 {
            (&a[0], &mut b[0])
        } else {
            (&b[0], &mut a[0])
        };
        let at = (x + 1) * slot + GUARD;
        let window = |k: usize| {
            let s = (x + k) * slot + GUARD - 1;
            &r.prev[k * plen + s..k * plen + s + L + 2]
        };
        let p2: [u16; 4] = std::array::from_fn(|k| r.p2[k * w + x] as u16);
        let pm = |k: usize| r.prev_min[k * (w + 2) + x + k] as u16;
        let mins = four_paths::<L>(
            &cost,
            [
                Path {
                    prev_min: side_min,
                    p2: p2[3],
                },
                Path {
                    prev_min: pm(0),
                    p2: p2[0],
                },
                Path {
                    prev_min: pm(1),
                    p2: p2[1],
                },
                Path {
                    prev_min: pm(2),
                    p2: p2[2],
                },
            ],
            r.p1,
            [&side_prev[..L + 2], window(0), window(1), window(2)],
            &mut side_next[1..L + 1],
            &mut c0[at..at + L],
            &mut c1[at..at + L],
            &mut c2[at..at + L],
            &mut r.sums[x * L..(x + 1) * L],
        );
        side_min = mins[0];
        m0[x + 1] = pair(mins[1]);
        m1[x + 1] = pair(mins[2]);
        m2[x + 1] = pair(mins[3]);
    }
}

/// One path's predecessor: the minimum of its costs, and the P2 of the step.
struct Path {
    prev_min: u16,
    p2: u16,
}

/// One step of four paths at a pixel: from each path's predecessor costs (`prev`, `L + 2`
/// lanes with BIG at both ends) writes its new costs into `next*` (`L` lanes) and their sum
/// into `sum`; returns the four new minima. Every output slice is its own argument, so the
/// compiler knows they do not overlap and vectorises the loop without run-time checks.
///
/// `min(t, m + P2) - m` is computed as `min(t - m, P2)`: `t >= m`, the same value.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn four_paths<const L: usize>(
    cost: &[u16; L],
    paths: [Path; 4],
    p1: u16,
    prev: [&[u16]; 4],
    next0: &mut [u16],
    next1: &mut [u16],
    next2: &mut [u16],
    next3: &mut [u16],
    sum: &mut [u16],
) -> [u16; 4] {
    let prev = prev.map(|p| &p[..L + 2]);
    let pm = paths.each_ref().map(|p| p.prev_min);
    let p2 = paths.each_ref().map(|p| p.p2);
    let step = |k: usize, i: usize, c: u16| -> u16 {
        let p = prev[k];
        let t = p[i + 1].min(p[i].min(p[i + 2]) + p1);
        (t - pm[k]).min(p2[k]) + c
    };
    // The results go to local arrays first: the compiler then knows they overlap nothing and
    // vectorises without run-time overlap checks; copying them out is cheap.
    let mut new = [[0u16; L]; 4];
    let mut total = [0u16; L];
    let mut mins = [u16::MAX; 4];
    for i in 0..L {
        let c = cost[i];
        let v = [step(0, i, c), step(1, i, c), step(2, i, c), step(3, i, c)];
        for k in 0..4 {
            new[k][i] = v[k];
            mins[k] = mins[k].min(v[k]);
        }
        total[i] = v[0] + v[1] + v[2] + v[3];
    }
    next0[..L].copy_from_slice(&new[0]);
    next1[..L].copy_from_slice(&new[1]);
    next2[..L].copy_from_slice(&new[2]);
    next3[..L].copy_from_slice(&new[3]);
    sum[..L].copy_from_slice(&total);
    mins
}
