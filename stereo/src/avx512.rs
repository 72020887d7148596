//! AVX-512 kernels of the row of a pass and of the winner-take-all, for `L` a multiple of 32
//! lanes (one 512-bit vector holds 32 u16 disparities).
//!
//! They compute exactly what the portable kernels compute (`sgm::row_portable`,
//! `select::select_row`; the tests compare them), with the work that the compiler does not
//! find by itself on the portable code:
//!
//! * the path along the row stays in registers from pixel to pixel; its `d ± 1` neighbours
//!   come from lane shifts instead of reloading the stored costs one lane off, which the
//!   store-to-load forwarding of the CPU cannot serve and which would stall the chain of
//!   dependent pixels;
//! * the minima of the four paths of a pixel are reduced together, the lanes of the four
//!   vectors folded into one;
//! * the matching costs are popcounts of 16-bit lanes (`vpopcntw`), already the width of
//!   the path costs;
//! * the sums that wait for the other pass go to memory with streaming stores and come back
//!   with prefetches;
//! * the winner, the uniqueness test (a compare against the margin, no second minimum) and
//!   the right image's disparity (a window of the `L` right pixels that the last `L` left
//!   pixels reach, slid by one lane per pixel) use masks and compares instead of
//!   `(cost, d)` keys.

use std::arch::x86_64::*;

use crate::Params;
use crate::census::PLANES;
use crate::select::{NO_MATCH, RowOutput};
use crate::sgm::{BIG, GUARD, MAX_LANES, OUTSIDE, PADDING, RowJob, path_len, slot_len};

/// Pixels ahead that the winner-take-all prefetches the parked sums of.
const PREFETCH: usize = 16;
/// Vectors of the most lanes.
const MAX_VECS: usize = MAX_LANES / 32;

/// Proof that the CPU runs the kernels (AVX-512 F, BW and BITALG): only [`Avx512::detect`]
/// makes one.
#[derive(Debug, Clone, Copy)]
pub struct Avx512(());

impl Avx512 {
    /// The token, if this CPU has the instructions.
    pub fn detect() -> Option<Self> {
        (is_x86_feature_detected!("avx512f")
            && is_x86_feature_detected!("avx512bw")
            && is_x86_feature_detected!("avx512bitalg"))
        .then_some(Self(()))
    }

    /// One row of a pass (see [`RowJob`]), `L` a multiple of 32.
    pub fn row<const L: usize>(self, r: &mut RowJob<'_>) {
        let w = r.width;
        assert!(L.is_multiple_of(32) && L <= MAX_LANES && r.max_disp <= L && w > 0);
        assert!(r.right_rev.len() >= PLANES * (w + L) && r.left.len() >= PLANES * w);
        assert!(r.p2.len() >= 4 * w && r.prev_min.len() >= 3 * (w + 2));
        assert!(r.prev.len() >= 3 * path_len(w, L) && r.cur.len() >= 3 * path_len(w, L));
        assert!(r.cur_min.len() >= 3 * (w + 2) && r.sums.len() >= w * L);
        // Streaming stores need whole aligned vectors.
        assert!(!r.stream || r.sums.as_ptr().align_offset(64) == 0);
        // SAFETY: the token proves the instructions; the lengths (and the alignment) are
        // checked above.
        unsafe { row_kernel::<L>(r) }
    }

    /// The winners of a row from the two passes' sums (see [`crate::select::select_row`]).
    pub fn select<const L: usize>(
        self,
        sums: &mut [u16],
        parked: &[u16],
        params: &Params,
        out: &mut RowOutput,
    ) {
        let w = out.raw.len();
        assert!(L.is_multiple_of(32) && L <= MAX_LANES && params.max_disp <= L);
        assert!(sums.len() >= w * L && parked.len() >= w * L && out.right.len() >= w);
        // SAFETY: the token proves the instructions; the lengths are checked above.
        unsafe { select_kernel::<L>(sums, parked, params, out) }
    }
}

/// A vector of 32 times `v`.
#[inline]
#[target_feature(enable = "avx512f,avx512bw")]
fn splat(v: u16) -> __m512i {
    _mm512_set1_epi16(v as i16)
}

/// Lanes `32 j .. 32 j + 32` of the lane numbers.
#[inline]
#[target_feature(enable = "avx512f,avx512bw")]
fn lane_numbers(j: usize) -> __m512i {
    let mut n = [0u16; 32];
    for (i, v) in n.iter_mut().enumerate() {
        *v = (32 * j + i) as u16;
    }
    // SAFETY: 64 bytes from a 64-byte array.
    unsafe { _mm512_loadu_epi16(n.as_ptr().cast()) }
}

/// The lane bits of vector `j` at or past `max_disp` (the padding lanes).
#[inline(always)]
fn padding_mask(j: usize, max_disp: usize) -> __mmask32 {
    let first = max_disp.saturating_sub(32 * j).min(32);
    if first == 32 { 0 } else { u32::MAX << first }
}

/// Permutation indices: lane `i` takes lane `i - 1`, lane 0 the last lane of the second
/// operand (`vpermt2w`).
#[inline]
#[target_feature(enable = "avx512f,avx512bw")]
fn shift_up_indices() -> __m512i {
    let mut n = [0u16; 32];
    for (i, v) in n.iter_mut().enumerate() {
        *v = if i == 0 { 63 } else { i as u16 - 1 };
    }
    // SAFETY: 64 bytes from a 64-byte array.
    unsafe { _mm512_loadu_epi16(n.as_ptr().cast()) }
}

/// Permutation indices: lane `i` takes lane `i + 1`, the last lane the first lane of the
/// second operand.
#[inline]
#[target_feature(enable = "avx512f,avx512bw")]
fn shift_down_indices() -> __m512i {
    let mut n = [0u16; 32];
    for (i, v) in n.iter_mut().enumerate() {
        *v = if i == 31 { 32 } else { i as u16 + 1 };
    }
    // SAFETY: 64 bytes from a 64-byte array.
    unsafe { _mm512_loadu_epi16(n.as_ptr().cast()) }
}

/// The u32 at `p` holding a u16 twice ([`crate::sgm::pair`]), broadcast: 32 times the u16.
///
/// # Safety
/// `p` must be valid for reads.
#[inline]
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn splat_pair(p: *const u32) -> __m512i {
    // SAFETY: per the caller.
    _mm512_set1_epi32(unsafe { p.read() } as i32)
}

/// The smallest of 32 u16 lanes.
#[inline]
#[target_feature(enable = "avx512f,avx512bw")]
fn min_lane(v: __m512i) -> u16 {
    let m = _mm256_min_epu16(_mm512_castsi512_si256(v), _mm512_extracti64x4_epi64::<1>(v));
    let m = _mm_min_epu16(_mm256_castsi256_si128(m), _mm256_extracti128_si256::<1>(m));
    _mm_cvtsi128_si32(_mm_minpos_epu16(m)) as u16
}

/// The row kernel: `sgm::row_portable` with the costs, the four paths and their minima
/// in vectors.
///
/// # Safety
/// The CPU has AVX-512 F, BW and BITALG, and the slices of `r` have the lengths that
/// [`Avx512::row`] checks.
#[target_feature(enable = "avx512f,avx512bw,avx512bitalg")]
unsafe fn row_kernel<const L: usize>(r: &mut RowJob<'_>) {
    let n = L / 32;
    let w = r.width;
    let slot = slot_len(L);
    let plen = path_len(w, L);
    let rlen = w + L;
    let big = splat(BIG);
    let ones = splat(u16::MAX);
    let p1 = splat(r.p1);
    let (up_idx, down_idx) = (shift_up_indices(), shift_down_indices());
    let mut lanes = [_mm512_setzero_si512(); MAX_VECS];
    let mut padding = [0; MAX_VECS];
    for j in 0..n {
        lanes[j] = lane_numbers(j);
        padding[j] = padding_mask(j, r.max_disp);
    }
    // Raw pointers: every index below is in bounds by the lengths that `Avx512::row` checks
    // (x < w), and the loop stays free of bounds checks.
    let prev = r.prev.as_ptr();
    let cur = r.cur.as_mut_ptr();
    let sums = r.sums.as_mut_ptr();
    let right = r.right_rev.as_ptr();
    let left = r.left.as_ptr();
    let p2s = r.p2.as_ptr();
    let prev_min = r.prev_min.as_ptr();
    let cur_min = r.cur_min.as_mut_ptr();
    let zero = _mm512_setzero_si512();
    // The path along the row: the previous pixel's costs and their minimum (broadcast).
    let mut side = [zero; MAX_VECS];
    let mut side_min = zero;
    #[repr(align(64))]
    struct Lanes([u32; 16]);
    let mut minima = Lanes([0; 16]);
    for i in 0..w {
        let x = if r.down { i } else { w - 1 - i };
        // Matching costs: the popcounts of the four census planes' xors.
        let mut cost = [zero; MAX_VECS];
        for p in 0..PLANES {
            // SAFETY: plane p of the census row.
            let l = unsafe { splat_pair(left.add(p * w + x)) };
            // SAFETY: lanes w - 1 - x .. w - 1 - x + L of plane p, inside `right_rev`.
            let plane = unsafe { right.add(p * rlen + w - 1 - x) };
            for (j, c) in cost.iter_mut().enumerate().take(n) {
                // SAFETY: see `plane`.
                let v = unsafe { _mm512_loadu_epi16(plane.add(32 * j).cast()) };
                *c = _mm512_add_epi16(*c, _mm512_popcnt_epi16(_mm512_xor_si512(l, v)));
            }
        }
        if x + 1 < r.max_disp {
            let xv = splat(x as u16);
            for j in 0..n {
                let k = _mm512_cmpgt_epu16_mask(lanes[j], xv) & !padding[j];
                cost[j] = _mm512_mask_mov_epi16(cost[j], k, splat(OUTSIDE));
            }
        }
        if r.max_disp < L {
            for j in 0..n {
                cost[j] = _mm512_mask_mov_epi16(cost[j], padding[j], splat(PADDING));
            }
        }
        // The three paths from the previous row, predecessors in columns x - 1, x, x + 1
        // (slots x, x + 1, x + 2); the new costs go to slot x + 1.
        let mut total = [zero; MAX_VECS];
        let mut mins = [ones; 4];
        for (k, path_min) in mins.iter_mut().enumerate().take(3) {
            // SAFETY: slot x + k of path k's minima, column x of path k's P2.
            let (pm, p2) = unsafe {
                (
                    splat_pair(prev_min.add(k * (w + 2) + x + k)),
                    splat_pair(p2s.add(k * w + x)),
                )
            };
            // SAFETY: slot x + k of path k and its guards, slot x + 1: inside the buffers.
            let (from, to) = unsafe {
                (
                    prev.add(k * plen + (x + k) * slot + GUARD),
                    cur.add(k * plen + (x + 1) * slot + GUARD),
                )
            };
            for j in 0..n {
                // SAFETY: lanes -1 ..= L of the slot (the guards included).
                let (lower, centre, upper) = unsafe {
                    let q = from.add(32 * j);
                    (
                        _mm512_loadu_epi16(q.sub(1).cast()),
                        _mm512_loadu_epi16(q.cast()),
                        _mm512_loadu_epi16(q.add(1).cast()),
                    )
                };
                let t =
                    _mm512_min_epu16(centre, _mm512_add_epi16(_mm512_min_epu16(lower, upper), p1));
                let v = _mm512_add_epi16(_mm512_min_epu16(_mm512_sub_epi16(t, pm), p2), cost[j]);
                // SAFETY: lanes 0..L of the slot.
                unsafe { _mm512_storeu_epi16(to.add(32 * j).cast(), v) };
                total[j] = if k == 0 {
                    v
                } else {
                    _mm512_add_epi16(total[j], v)
                };
                *path_min = _mm512_min_epu16(*path_min, v);
            }
        }
        // The path along the row, from the previous pixel in registers.
        // SAFETY: column x of the P2 of the path along the row.
        let p2 = unsafe { splat_pair(p2s.add(3 * w + x)) };
        let mut next = [zero; MAX_VECS];
        for j in 0..n {
            let below = if j == 0 { big } else { side[j - 1] };
            let above = if j + 1 == n { big } else { side[j + 1] };
            let lower = _mm512_permutex2var_epi16(side[j], up_idx, below);
            let upper = _mm512_permutex2var_epi16(side[j], down_idx, above);
            let t = _mm512_min_epu16(
                side[j],
                _mm512_add_epi16(_mm512_min_epu16(lower, upper), p1),
            );
            let v = _mm512_add_epi16(_mm512_min_epu16(_mm512_sub_epi16(t, side_min), p2), cost[j]);
            next[j] = v;
            mins[3] = _mm512_min_epu16(mins[3], v);
            // SAFETY: lanes 0..L of column x of `sums`.
            unsafe {
                let at = sums.add(x * L + 32 * j).cast();
                let sum = _mm512_add_epi16(total[j], v);
                if r.stream {
                    _mm512_stream_si512(at, sum);
                } else {
                    _mm512_storeu_epi16(at.cast(), sum);
                }
            }
        }
        side = next;
        // The four minima at once: fold the 128-bit quarters of the four vectors into one
        // vector, a quarter per path, then the 8 lanes of each quarter into its first.
        let ab = _mm512_min_epu16(
            _mm512_shuffle_i64x2::<0x44>(mins[0], mins[1]),
            _mm512_shuffle_i64x2::<0xee>(mins[0], mins[1]),
        );
        let cd = _mm512_min_epu16(
            _mm512_shuffle_i64x2::<0x44>(mins[2], mins[3]),
            _mm512_shuffle_i64x2::<0xee>(mins[2], mins[3]),
        );
        let mut m = _mm512_min_epu16(
            _mm512_shuffle_i64x2::<0x88>(ab, cd),
            _mm512_shuffle_i64x2::<0xdd>(ab, cd),
        );
        m = _mm512_min_epu16(m, _mm512_bsrli_epi128::<8>(m));
        m = _mm512_min_epu16(m, _mm512_srli_epi64::<32>(m));
        // Both words of the first u32 of each quarter: the minimum as a pair.
        m = _mm512_min_epu16(m, _mm512_shufflelo_epi16::<0b1011_0001>(m));
        side_min = _mm512_permutexvar_epi32(_mm512_set1_epi32(12), m);
        // SAFETY: 64 bytes into a 64-byte aligned array; slot x + 1 of the three paths.
        unsafe {
            _mm512_store_si512((&raw mut minima.0).cast(), m);
            for k in 0..3 {
                cur_min.add(k * (w + 2) + x + 1).write(minima.0[4 * k]);
            }
        }
    }
    if r.stream {
        // Streaming stores are not ordered with the later release of the row.
        _mm_sfence();
    }
}

/// The winner-take-all kernel: `select::select_row` with the minima, the uniqueness test and
/// the right image's disparity in vectors.
///
/// # Safety
/// The CPU has AVX-512 F and BW, and the slices have the lengths that [`Avx512::select`]
/// checks.
#[target_feature(enable = "avx512f,avx512bw")]
unsafe fn select_kernel<const L: usize>(
    sums: &mut [u16],
    parked: &[u16],
    params: &Params,
    out: &mut RowOutput,
) {
    let n = L / 32;
    let w = out.raw.len();
    let max_disp = params.max_disp;
    let uniq = u32::from(params.uniqueness);
    let ones = splat(u16::MAX);
    let up_idx = shift_up_indices();
    let mut lanes = [_mm512_setzero_si512(); MAX_VECS];
    let mut padding = [0; MAX_VECS];
    for j in 0..n {
        lanes[j] = lane_numbers(j);
        padding[j] = padding_mask(j, max_disp);
    }
    // The right pixels x, x - 1, ..., x - L + 1 that pixel x reaches (lane d: right pixel
    // x - d): the cheapest cost seen and its disparity.
    let mut window_cost = [ones; MAX_VECS];
    let mut window_disp = [splat(NO_MATCH); MAX_VECS];
    #[repr(align(64))]
    struct Lanes([u16; MAX_LANES]);
    let mut lanes_out = Lanes([0; MAX_LANES]);
    let sums: &[u16] = sums;
    let (own, other) = (sums.as_ptr(), parked.as_ptr());
    let padded = max_disp < L;
    // The outputs as slices of length w: no bounds checks (nor length reloads) in the loop.
    let right_out = &mut out.right[..w];
    let win = &mut out.winners;
    let (best_out, unique_out) = (&mut win.best[..w], &mut win.unique[..w]);
    let [lower_out, centre_out, upper_out] = &mut win.costs;
    let (lower_out, centre_out, upper_out) = (
        &mut lower_out[..w],
        &mut centre_out[..w],
        &mut upper_out[..w],
    );
    for x in 0..w {
        // The parked row comes from memory: ask for it ahead.
        for line in 0..L / 32 {
            let ahead = (x + PREFETCH).min(w - 1) * L + 32 * line;
            // SAFETY: inside `parked`; a prefetch reads nothing.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(other.add(ahead).cast()) };
        }
        let mut s = [ones; MAX_VECS];
        for j in 0..n {
            // SAFETY: lanes 0..L of column x of both rows.
            unsafe {
                let at = x * L + 32 * j;
                let v = _mm512_add_epi16(
                    _mm512_loadu_epi16(own.add(at).cast()),
                    _mm512_loadu_epi16(other.add(at).cast()),
                );
                // The padding lanes never win.
                s[j] = if padded {
                    _mm512_mask_mov_epi16(v, padding[j], ones)
                } else {
                    v
                };
            }
        }
        let mut m = s[0];
        for v in &s[1..n] {
            m = _mm512_min_epu16(m, *v);
        }
        let best_cost = min_lane(m);
        // The first lane of the minimum.
        let mut best = 0;
        for (j, v) in s.iter().enumerate().take(n) {
            let hits = _mm512_cmpeq_epu16_mask(*v, splat(best_cost));
            if hits != 0 {
                best = 32 * j + hits.trailing_zeros() as usize;
                break;
            }
        }
        // The right image's disparity: slide the window by one right pixel, keep the first
        // (smallest) disparity of the cheapest.
        for j in (0..n).rev() {
            let (below_cost, below_disp) = if j == 0 {
                (ones, splat(NO_MATCH))
            } else {
                (window_cost[j - 1], window_disp[j - 1])
            };
            window_cost[j] = _mm512_permutex2var_epi16(window_cost[j], up_idx, below_cost);
            window_disp[j] = _mm512_permutex2var_epi16(window_disp[j], up_idx, below_disp);
        }
        for j in 0..n {
            let cheaper = _mm512_cmplt_epu16_mask(s[j], window_cost[j]);
            window_cost[j] = _mm512_mask_mov_epi16(window_cost[j], cheaper, s[j]);
            window_disp[j] = _mm512_mask_mov_epi16(window_disp[j], cheaper, lanes[j]);
        }
        if x + 1 >= L {
            // Right pixel x - L + 1 is complete: no later left pixel reaches it.
            let last = _mm512_extracti32x4_epi32::<3>(window_disp[n - 1]);
            right_out[x + 1 - L] = _mm_extract_epi16::<7>(last) as u16;
        }
        // Uniqueness: every disparity more than one away must cost more than the margin,
        // `100 s > (100 + u) best`, that is `s > (100 + u) best / 100` (integers): no lane
        // away from the winner at or below that.
        let unique = uniq == 0 || {
            let limit = splat((u32::from(best_cost) * (100 + uniq) / 100).min(0xffff) as u16);
            // The lanes best - 1 ..= best + 1: lane - (best - 1) <= 2, wrapping.
            let from = splat((best as u16).wrapping_sub(1));
            let mut cheap = 0;
            for (j, v) in s.iter().enumerate().take(n) {
                let near = _mm512_cmple_epu16_mask(_mm512_sub_epi16(lanes[j], from), splat(2));
                cheap |= _mm512_mask_cmple_epu16_mask(!padding[j], *v, limit) & !near;
            }
            cheap == 0
        };
        // The costs around the winner, for the sub-pixel step.
        for (j, v) in s.iter().enumerate().take(n) {
            // SAFETY: 64 bytes into lanes 32 j .. 32 j + 32 of a 64-byte aligned array.
            unsafe { _mm512_store_si512(lanes_out.0.as_mut_ptr().add(32 * j).cast(), *v) };
        }
        best_out[x] = best as u16;
        unique_out[x] = unique;
        lower_out[x] = lanes_out.0[best.saturating_sub(1)];
        centre_out[x] = lanes_out.0[best];
        upper_out[x] = lanes_out.0[(best + 1).min(L - 1)];
    }
    crate::select::refine(&out.winners, max_disp, &mut out.raw);
    // The right pixels that the last pixels reach are complete too.
    for (j, v) in window_disp.iter().enumerate().take(n) {
        // SAFETY: 64 bytes into lanes 32 j .. 32 j + 32 of a 64-byte aligned array.
        unsafe { _mm512_store_si512(lanes_out.0.as_mut_ptr().add(32 * j).cast(), *v) };
    }
    for (d, &disp) in lanes_out.0[..L.min(w)].iter().enumerate() {
        out.right[w - 1 - d] = disp;
    }
}
