//! Post-filters of a disparity image: 3x3 median, speckle removal, row-wise hole filling.

use rayon::prelude::*;

/// A sorting network for 9 values (25 compare-exchanges): calls `$ce!(a, b)` for each
/// compare-exchange in order. A macro, so that the median unrolls it (looping over a table
/// keeps the values on the stack).
macro_rules! sort9 {
    ($ce:ident) => {
        $ce!(0, 1);
        $ce!(3, 4);
        $ce!(6, 7);
        $ce!(1, 2);
        $ce!(4, 5);
        $ce!(7, 8);
        $ce!(0, 1);
        $ce!(3, 4);
        $ce!(6, 7);
        $ce!(0, 3);
        $ce!(3, 6);
        $ce!(0, 3);
        $ce!(1, 4);
        $ce!(4, 7);
        $ce!(1, 4);
        $ce!(2, 5);
        $ce!(5, 8);
        $ce!(2, 5);
        $ce!(1, 3);
        $ce!(5, 7);
        $ce!(2, 6);
        $ce!(4, 6);
        $ce!(2, 4);
        $ce!(2, 3);
        $ce!(5, 6);
    };
}

/// Pixels per block of the median: the network runs on all of them at once.
const BLOCK: usize = 64;

/// The bits of `f32::INFINITY`: past those of every finite non-negative f32.
const INFINITY_BITS: u32 = 0x7f80_0000;

/// The median of the valid values of each pixel's 3x3 neighbourhood, for valid pixels
/// (invalid ones stay invalid).
///
/// The values must be non-negative or `INFINITY` (disparities): their bits then sort as the
/// values do, and the network sorts integers.
pub fn median3(src: &[f32], w: usize, h: usize, dst: &mut [f32]) {
    dst.par_chunks_mut(w).enumerate().for_each_init(
        || vec![0u32; 3 * (w + 2 + BLOCK)],
        |rows, (y, row)| median_row(src, w, h, y, row, rows),
    );
}

#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl",
    "x86_64+avx2+fma",
    "x86_64+sse4.2"
))]
fn median_row(src: &[f32], w: usize, h: usize, y: usize, row: &mut [f32], rows: &mut [u32]) {
    // Rows y - 1, y, y + 1 as bits, with an invalid pixel on both sides and a block of slack.
    let pw = w + 2 + BLOCK;
    for (dy, r) in rows.chunks_exact_mut(pw).enumerate() {
        r.fill(INFINITY_BITS);
        let yy = (y + dy).wrapping_sub(1);
        if yy < h {
            for (d, s) in r[1..w + 1].iter_mut().zip(&src[yy * w..(yy + 1) * w]) {
                *d = s.to_bits();
            }
        }
    }
    let rows = &*rows;
    for x0 in (0..w).step_by(BLOCK) {
        // v[k][j]: neighbour k of pixel x0 + j (invalid and outside = INFINITY, sorted last).
        let mut v = [[0u32; BLOCK]; 9];
        for (k, vk) in v.iter_mut().enumerate() {
            let (dy, dx) = (k / 3, k % 3);
            vk.copy_from_slice(&rows[dy * pw + x0 + dx..][..BLOCK]);
        }
        let mut valid = [0u32; BLOCK];
        for vk in &v {
            for (n, &b) in valid.iter_mut().zip(vk) {
                *n += u32::from(b < INFINITY_BITS);
            }
        }
        let centre = v[4];
        macro_rules! ce {
            ($a:expr, $b:expr) => {
                for j in 0..BLOCK {
                    let (p, q) = (v[$a][j], v[$b][j]);
                    v[$a][j] = p.min(q);
                    v[$b][j] = p.max(q);
                }
            };
        }
        sort9!(ce);
        // The middle one of the valid values, for valid centres: the one of rank
        // `valid / 2` (at most 4), picked with masks (exactly one rank matches).
        let mut median = [0u32; BLOCK];
        for (k, vk) in v.iter().enumerate().take(5) {
            for j in 0..BLOCK {
                let take = u32::from(valid[j] / 2 == k as u32).wrapping_neg();
                median[j] |= vk[j] & take;
            }
        }
        for ((out, &m), &c) in row[x0..].iter_mut().zip(&median).zip(&centre) {
            *out = f32::from_bits(if c < INFINITY_BITS { m } else { c });
        }
    }
}

/// Invalidates connected regions (4-neighbours differing by at most `range`) of fewer than
/// `window` pixels, as OpenCV's `filterSpeckles` does.
///
/// The regions are found with a union-find over the runs of each row (the valid pixels that
/// join their left neighbour): two runs of neighbouring rows are joined where they overlap
/// and one of the pixel pairs there joins.
pub fn speckles(disp: &mut [f32], w: usize, h: usize, window: usize, range: f32) {
    let joins = |a: f32, b: f32| (a - b).abs() <= range;
    // Per run: first and past-the-last pixel; the union-find's parents and region sizes.
    let mut runs: Vec<(u32, u32)> = Vec::new();
    let mut parent: Vec<u32> = Vec::new();
    let mut size: Vec<u32> = Vec::new();
    let find = |parent: &mut [u32], mut i: u32| {
        while parent[i as usize] != i {
            let up = parent[parent[i as usize] as usize];
            parent[i as usize] = up;
            i = up;
        }
        i
    };
    let mut above_first = 0;
    for y in 0..h {
        let row = &disp[y * w..(y + 1) * w];
        let first = runs.len();
        let mut x = 0;
        while x < w {
            if !row[x].is_finite() {
                x += 1;
                continue;
            }
            let start = x;
            x += 1;
            while x < w && row[x].is_finite() && joins(row[x], row[x - 1]) {
                x += 1;
            }
            parent.push(runs.len() as u32);
            size.push((x - start) as u32);
            runs.push(((y * w + start) as u32, (y * w + x) as u32));
        }
        if y > 0 {
            // The overlaps of the runs above with these, both in column order.
            let above = &disp[(y - 1) * w..y * w];
            let (mut i, mut j) = (above_first, first);
            while i < first && j < runs.len() {
                let (a0, a1) = (
                    runs[i].0 as usize - (y - 1) * w,
                    runs[i].1 as usize - (y - 1) * w,
                );
                let (b0, b1) = (runs[j].0 as usize - y * w, runs[j].1 as usize - y * w);
                let (lo, hi) = (a0.max(b0), a1.min(b1));
                if lo < hi && (lo..hi).any(|x| joins(row[x], above[x])) {
                    let (a, b) = (find(&mut parent, i as u32), find(&mut parent, j as u32));
                    if a != b {
                        let (big, small) = if size[a as usize] >= size[b as usize] {
                            (a, b)
                        } else {
                            (b, a)
                        };
                        parent[small as usize] = big;
                        size[big as usize] += size[small as usize];
                    }
                }
                if a1 <= b1 {
                    i += 1;
                } else {
                    j += 1;
                }
            }
        }
        above_first = first;
    }
    for (id, &(start, end)) in runs.iter().enumerate() {
        let root = find(&mut parent, id as u32);
        if (size[root as usize] as usize) < window {
            disp[start as usize..end as usize].fill(f32::INFINITY);
        }
    }
}

/// Fills each run of invalid pixels of a row with the lower (farther) of the valid
/// disparities at its two ends, or the one end that exists.
pub fn fill_rows(disp: &mut [f32], w: usize) {
    disp.par_chunks_mut(w).for_each(|row| {
        let mut x = 0;
        while x < w {
            if row[x].is_finite() {
                x += 1;
                continue;
            }
            let start = x;
            while x < w && !row[x].is_finite() {
                x += 1;
            }
            let left = start.checked_sub(1).map(|i| row[i]);
            let right = (x < w).then(|| row[x]);
            let value = match (left, right) {
                (Some(l), Some(r)) => l.min(r),
                (Some(v), None) | (None, Some(v)) => v,
                (None, None) => continue,
            };
            row[start..x].fill(value);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_regions_go_large_ones_stay() {
        let (w, h) = (10, 10);
        let mut d = vec![5.0f32; w * h];
        d[3 * w + 3] = 30.0; // a one-pixel speckle
        d[3 * w + 4] = 30.5;
        speckles(&mut d, w, h, 4, 1.0);
        assert!(d[3 * w + 3].is_infinite() && d[3 * w + 4].is_infinite());
        assert_eq!(d.iter().filter(|v| v.is_finite()).count(), w * h - 2);
    }

    /// Random disparities: noisy plateaus of several sizes, with holes.
    fn random_disparities(w: usize, h: usize, seed: u32) -> Vec<f32> {
        let mut state = seed;
        let mut next = move || {
            state = state.wrapping_mul(1664525).wrapping_add(1013904223);
            state >> 8
        };
        let mut d = vec![0.0f32; w * h];
        for (i, v) in d.iter_mut().enumerate() {
            let (x, y) = (i % w, i / w);
            let plateau = ((x / 7) * 5 + (y / 5) * 3) % 11;
            *v = match next() % 16 {
                0 | 1 => f32::INFINITY,
                2 => (next() % 64) as f32,
                _ => plateau as f32 * 2.5 + (next() % 8) as f32 * 0.25,
            };
        }
        d
    }

    /// The region search of OpenCV (a flood fill per region), to check [`speckles`] against.
    fn speckles_flood_fill(disp: &mut [f32], w: usize, h: usize, window: usize, range: f32) {
        let mut seen = vec![false; disp.len()];
        let mut stack = Vec::new();
        let mut members = Vec::new();
        for start in 0..disp.len() {
            if seen[start] || !disp[start].is_finite() {
                continue;
            }
            seen[start] = true;
            stack.push(start);
            members.clear();
            while let Some(p) = stack.pop() {
                members.push(p);
                let (x, y) = (p % w, p / w);
                let v = disp[p];
                let mut visit = |q: usize| {
                    if !seen[q] && disp[q].is_finite() && (disp[q] - v).abs() <= range {
                        seen[q] = true;
                        stack.push(q);
                    }
                };
                if x > 0 {
                    visit(p - 1);
                }
                if x + 1 < w {
                    visit(p + 1);
                }
                if y > 0 {
                    visit(p - w);
                }
                if y + 1 < h {
                    visit(p + w);
                }
            }
            if members.len() < window {
                for &p in &members {
                    disp[p] = f32::INFINITY;
                }
            }
        }
    }

    #[test]
    fn speckles_match_a_flood_fill() {
        for (seed, (w, h)) in [(1, 1), (2, 30), (37, 23), (100, 61)]
            .into_iter()
            .enumerate()
        {
            let d = random_disparities(w, h, seed as u32);
            for (window, range) in [(1, 1.0), (4, 0.5), (20, 1.0), (100, 3.0)] {
                let (mut a, mut b) = (d.clone(), d.clone());
                speckles(&mut a, w, h, window, range);
                speckles_flood_fill(&mut b, w, h, window, range);
                assert_eq!(a, b, "{w}x{h} window {window} range {range}");
            }
        }
    }

    #[test]
    fn median_matches_a_sort() {
        for (seed, (w, h)) in [(1, 1), (2, 3), (17, 5), (40, 9)].into_iter().enumerate() {
            let d = random_disparities(w, h, seed as u32);
            let mut out = vec![0.0; w * h];
            median3(&d, w, h, &mut out);
            for y in 0..h {
                for x in 0..w {
                    let mut valid: Vec<f32> = (0..9)
                        .filter_map(|k| {
                            let (xx, yy) =
                                ((x + k % 3).checked_sub(1)?, (y + k / 3).checked_sub(1)?);
                            (xx < w && yy < h).then(|| d[yy * w + xx])
                        })
                        .filter(|v| v.is_finite())
                        .collect();
                    valid.sort_by(f32::total_cmp);
                    let expected = if d[y * w + x].is_finite() {
                        valid[valid.len() / 2]
                    } else {
                        f32::INFINITY
                    };
                    assert_eq!(out[y * w + x], expected, "{w}x{h} at {x},{y}");
                }
            }
        }
    }

    #[test]
    fn holes_take_the_background_side() {
        let inf = f32::INFINITY;
        let mut row = vec![9.0, inf, inf, 4.0, inf, inf];
        fill_rows(&mut row, 6);
        assert_eq!(row, vec![9.0, 4.0, 4.0, 4.0, 4.0, 4.0]);
        let mut empty = vec![inf; 3];
        fill_rows(&mut empty, 3);
        assert!(empty.iter().all(|v| v.is_infinite()));
    }

    #[test]
    fn the_network_sorts_every_zero_one_input() {
        // The 0-1 principle: a comparator network that sorts all 512 binary inputs sorts all.
        for bits in 0u32..512 {
            let mut v: [u8; 9] = std::array::from_fn(|i| ((bits >> i) & 1) as u8);
            macro_rules! ce {
                ($a:expr, $b:expr) => {
                    let (p, q) = (v[$a], v[$b]);
                    v[$a] = p.min(q);
                    v[$b] = p.max(q);
                };
            }
            sort9!(ce);
            assert!(v.windows(2).all(|p| p[0] <= p[1]), "{bits:09b} -> {v:?}");
        }
    }

    #[test]
    fn median_ignores_invalid_neighbours() {
        let inf = f32::INFINITY;
        let src = vec![1.0, 1.0, inf, 1.0, 9.0, inf, 1.0, 1.0, inf];
        let mut dst = vec![0.0; 9];
        median3(&src, 3, 3, &mut dst);
        assert_eq!(dst[4], 1.0);
        assert!(dst[2].is_infinite());
    }
}
