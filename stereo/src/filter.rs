//! Post-filters of a disparity image: 3x3 median, speckle removal, row-wise hole filling.

use rayon::prelude::*;

/// A sorting network for 9 values (25 compare-exchanges).
const SORT9: [(usize, usize); 25] = [
    (0, 1),
    (3, 4),
    (6, 7),
    (1, 2),
    (4, 5),
    (7, 8),
    (0, 1),
    (3, 4),
    (6, 7),
    (0, 3),
    (3, 6),
    (0, 3),
    (1, 4),
    (4, 7),
    (1, 4),
    (2, 5),
    (5, 8),
    (2, 5),
    (1, 3),
    (5, 7),
    (2, 6),
    (4, 6),
    (2, 4),
    (2, 3),
    (5, 6),
];

/// Pixels per block of the median: the network runs on all of them at once.
const BLOCK: usize = 16;

/// The median of the valid values of each pixel's 3x3 neighbourhood, for valid pixels
/// (invalid ones stay invalid).
pub fn median3(src: &[f32], w: usize, h: usize, dst: &mut [f32]) {
    dst.par_chunks_mut(w)
        .enumerate()
        .for_each(|(y, row)| median_row(src, w, h, y, row));
}

#[multiversion::multiversion(targets(
    "x86_64+avx512f+avx512bw+avx512vl",
    "x86_64+avx2+fma",
    "x86_64+sse4.2"
))]
fn median_row(src: &[f32], w: usize, h: usize, y: usize, row: &mut [f32]) {
    let at = |yy: usize, xx: usize| {
        if yy < h && xx < w {
            src[yy * w + xx]
        } else {
            f32::INFINITY
        }
    };
    for x0 in (0..w).step_by(BLOCK) {
        // v[k][j]: neighbour k of pixel x0 + j (invalid and outside = INFINITY, sorted last).
        let mut v = [[f32::INFINITY; BLOCK]; 9];
        let mut valid = [0usize; BLOCK];
        for j in 0..BLOCK.min(w - x0) {
            let x = x0 + j;
            for dy in 0..3 {
                for dx in 0..3 {
                    let value = at((y + dy).wrapping_sub(1), (x + dx).wrapping_sub(1));
                    v[dy * 3 + dx][j] = value;
                    valid[j] += usize::from(value.is_finite());
                }
            }
        }
        for (a, b) in SORT9 {
            let (lo, hi) = v.split_at_mut(b);
            let (va, vb) = (&mut lo[a], &mut hi[0]);
            for j in 0..BLOCK {
                let (p, q) = (va[j], vb[j]);
                va[j] = p.min(q);
                vb[j] = p.max(q);
            }
        }
        for (j, out) in row[x0..].iter_mut().take(BLOCK).enumerate() {
            let centre = src[y * w + x0 + j];
            *out = if centre.is_finite() {
                v[valid[j] / 2][j]
            } else {
                f32::INFINITY
            };
        }
    }
}

/// Invalidates connected regions (4-neighbours differing by at most `range`) of fewer than
/// `window` pixels, as OpenCV's `filterSpeckles` does.
pub fn speckles(disp: &mut [f32], w: usize, h: usize, window: usize, range: f32) {
    const UNSEEN: u32 = u32::MAX;
    let mut label = vec![UNSEEN; disp.len()];
    let mut region_small: Vec<bool> = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    let mut members: Vec<usize> = Vec::new();
    for start in 0..disp.len() {
        if label[start] != UNSEEN || !disp[start].is_finite() {
            continue;
        }
        let id = region_small.len() as u32;
        label[start] = id;
        stack.push(start);
        members.clear();
        while let Some(p) = stack.pop() {
            members.push(p);
            let (x, y) = (p % w, p / w);
            let v = disp[p];
            let mut visit = |q: usize| {
                if label[q] == UNSEEN && disp[q].is_finite() && (disp[q] - v).abs() <= range {
                    label[q] = id;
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
        let small = members.len() < window;
        region_small.push(small);
        if small {
            for &p in &members {
                disp[p] = f32::INFINITY;
            }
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
            for (a, b) in SORT9 {
                let (p, q) = (v[a], v[b]);
                v[a] = p.min(q);
                v[b] = p.max(q);
            }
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
