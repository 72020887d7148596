//! Binary-mask and region-map tools: opening, connected components, perimeters, box means.

/// Erodes then dilates `mask` (0 or 1 per pixel) by a `k x k` square (lbpExtract's opening
/// by `minWidth`): removes lines thinner than `k`. `k <= 1` leaves it unchanged.
pub(crate) fn open(mask: &mut [u8], w: usize, h: usize, k: usize, tmp: &mut Vec<u8>) {
    if k <= 1 {
        return;
    }
    morph(mask, w, h, k, true, tmp);
    morph(mask, w, h, k, false, tmp);
}

/// Erodes (`erode`) or dilates `mask` by a `k x k` square, separably, with running counts
/// of set pixels. Outside the image counts as set for erosion and clear for dilation, so
/// the border does not eat objects.
fn morph(mask: &mut [u8], w: usize, h: usize, k: usize, erode: bool, tmp: &mut Vec<u8>) {
    let before = (k - 1) / 2;
    let after = k - 1 - before;
    let outside = u16::from(erode);
    let hit = |count: u16| u8::from(if erode { count == k as u16 } else { count > 0 });
    tmp.clear();
    tmp.resize(w * h, 0);
    // Rows.
    for (row, out) in mask.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        let at = |i: isize| -> u16 {
            if i < 0 || i >= w as isize {
                outside
            } else {
                u16::from(row[i as usize])
            }
        };
        let mut count: u16 = (-(before as isize)..=after as isize).map(at).sum();
        for (i, o) in out.iter_mut().enumerate() {
            *o = hit(count);
            count += at(i as isize + after as isize + 1);
            count -= at(i as isize - before as isize);
        }
    }
    // Columns: one running count per column, a row at a time.
    let mut count = vec![0u16; w];
    let add_row = |v: isize, tmp: &[u8], count: &mut [u16], add: bool| {
        for (u, c) in count.iter_mut().enumerate() {
            let x = if v < 0 || v >= h as isize {
                outside
            } else {
                u16::from(tmp[v as usize * w + u])
            };
            if add {
                *c += x;
            } else {
                *c -= x;
            }
        }
    };
    for v in -(before as isize)..=after as isize {
        add_row(v, tmp, &mut count, true);
    }
    for v in 0..h {
        for (m, &c) in mask[v * w..(v + 1) * w].iter_mut().zip(&count) {
            *m = hit(c);
        }
        add_row(v as isize + after as isize + 1, tmp, &mut count, true);
        add_row(v as isize - before as isize, tmp, &mut count, false);
    }
}

/// A union-find forest over region ids.
#[derive(Debug, Default)]
pub(crate) struct UnionFind {
    parent: Vec<u32>,
    size: Vec<u32>,
}

impl UnionFind {
    /// `n` singletons.
    pub(crate) fn reset(&mut self, n: usize) {
        self.parent.clear();
        self.parent.extend(0..n as u32);
        self.size.clear();
        self.size.resize(n, 1);
    }

    /// The root of `x`, halving paths.
    pub(crate) fn find(&mut self, mut x: u32) -> u32 {
        while self.parent[x as usize] != x {
            let p = self.parent[x as usize];
            self.parent[x as usize] = self.parent[p as usize];
            x = p;
        }
        x
    }

    /// Joins the sets of `a` and `b`; returns the new root.
    pub(crate) fn union(&mut self, a: u32, b: u32) -> u32 {
        let (a, b) = (self.find(a), self.find(b));
        if a == b {
            return a;
        }
        let (big, small) = if self.size[a as usize] >= self.size[b as usize] {
            (a, b)
        } else {
            (b, a)
        };
        self.parent[small as usize] = big;
        self.size[big as usize] += self.size[small as usize];
        big
    }
}

/// Labels the connected components (8-connected, or 4-connected unless `eight`) of the
/// non-zero pixels of `mask` as 1, 2, ... in `labels` (0 elsewhere); returns how many
/// there are.
pub(crate) fn components(
    mask: &[u8],
    w: usize,
    h: usize,
    eight: bool,
    labels: &mut Vec<u32>,
    uf: &mut UnionFind,
) -> u32 {
    labels.clear();
    labels.resize(w * h, 0);
    uf.reset(w * h / 2 + 2);
    let mut next = 1u32;
    for v in 0..h {
        for u in 0..w {
            let p = v * w + u;
            if mask[p] == 0 {
                continue;
            }
            let mut l = 0u32;
            let join = |q: usize, l: &mut u32, uf: &mut UnionFind| {
                let lq = labels[q];
                if lq != 0 {
                    if *l == 0 {
                        *l = lq;
                    } else if *l != lq {
                        uf.union(*l, lq);
                    }
                }
            };
            if u > 0 {
                join(p - 1, &mut l, uf);
            }
            if v > 0 {
                if eight && u > 0 {
                    join(p - w - 1, &mut l, uf);
                }
                join(p - w, &mut l, uf);
                if eight && u + 1 < w {
                    join(p - w + 1, &mut l, uf);
                }
            }
            if l == 0 {
                if next as usize >= uf.parent.len() {
                    let n = uf.parent.len();
                    uf.parent.extend(n as u32..2 * n as u32);
                    uf.size.resize(2 * n, 1);
                }
                l = next;
                next += 1;
            }
            labels[p] = l;
        }
    }
    // Compact the roots to 1..=count.
    let mut remap = vec![0u32; next as usize];
    let mut count = 0;
    for l in 1..next {
        let r = uf.find(l);
        if remap[r as usize] == 0 {
            count += 1;
            remap[r as usize] = count;
        }
        remap[l as usize] = remap[r as usize];
    }
    for l in labels.iter_mut() {
        *l = remap[*l as usize];
    }
    count
}

/// Fills the holes of the regions: every 4-connected part of the background that does not
/// touch the image border and borders one region only joins that region (lbpExtract fills
/// its contours). `mask` and `labels` are scratch space.
pub(crate) fn fill_holes(
    regions: &mut [u32],
    w: usize,
    h: usize,
    mask: &mut Vec<u8>,
    labels: &mut Vec<u32>,
    uf: &mut UnionFind,
) {
    mask.clear();
    mask.extend(regions.iter().map(|&r| u8::from(r == 0)));
    let count = components(mask, w, h, false, labels, uf) as usize;
    // Per background part: the one region it borders (0 none yet, u32::MAX several or the
    // image border).
    const OPEN: u32 = u32::MAX;
    let mut owner = vec![0u32; count + 1];
    let see = |hole: u32, r: u32, owner: &mut [u32]| {
        let o = &mut owner[hole as usize];
        if *o == 0 {
            *o = r;
        } else if *o != r {
            *o = OPEN;
        }
    };
    for v in 0..h {
        for u in 0..w {
            let p = v * w + u;
            let hole = labels[p];
            if hole == 0 {
                continue;
            }
            if u == 0 || v == 0 || u + 1 == w || v + 1 == h {
                owner[hole as usize] = OPEN;
                continue;
            }
            for q in [p - 1, p + 1, p - w, p + w] {
                if regions[q] != 0 {
                    see(hole, regions[q], &mut owner);
                }
            }
        }
    }
    for (r, &hole) in regions.iter_mut().zip(labels.iter()) {
        if hole != 0 && owner[hole as usize] != OPEN && owner[hole as usize] != 0 {
            *r = owner[hole as usize];
        }
    }
}

/// Per region id (`0..=count`) of `regions`: its area and the number of its pixels with a
/// 4-neighbour outside it (or on the image border), a perimeter in pixels like the
/// arc length of its contour.
pub(crate) fn area_perimeter(
    regions: &[u32],
    w: usize,
    h: usize,
    count: u32,
    out: &mut Vec<(u32, u32)>,
) {
    out.clear();
    out.resize(count as usize + 1, (0, 0));
    for v in 0..h {
        for u in 0..w {
            let p = v * w + u;
            let r = regions[p];
            if r == 0 {
                continue;
            }
            let e = &mut out[r as usize];
            e.0 += 1;
            let edge = u == 0
                || v == 0
                || u + 1 == w
                || v + 1 == h
                || regions[p - 1] != r
                || regions[p + 1] != r
                || regions[p - w] != r
                || regions[p + w] != r;
            e.1 += u32::from(edge);
        }
    }
}

/// The mean of `src` over a `(2k + 1)^2` box around every pixel (clipped at the border),
/// separably with running sums; `tmp` is scratch space.
pub(crate) fn box_mean(
    src: &[f32],
    w: usize,
    h: usize,
    k: usize,
    tmp: &mut Vec<f32>,
    out: &mut Vec<f32>,
) {
    // Rows: sums over [u - k, u + k] (clipped), divided by the count.
    tmp.clear();
    tmp.resize(w * h, 0.0);
    for (row, dst) in src.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        let mut acc: f32 = row[..k.min(w)].iter().sum();
        for u in 0..w {
            if u + k < w {
                acc += row[u + k];
            }
            if u > k {
                acc -= row[u - k - 1];
            }
            let n = (u + k + 1).min(w) - u.saturating_sub(k);
            dst[u] = acc / n as f32;
        }
    }
    // Columns, a row of running sums at a time.
    out.clear();
    out.resize(w * h, 0.0);
    let mut acc = vec![0f32; w];
    for v in 0..k.min(h) {
        for (a, &x) in acc.iter_mut().zip(&tmp[v * w..(v + 1) * w]) {
            *a += x;
        }
    }
    for v in 0..h {
        if v + k < h {
            for (a, &x) in acc.iter_mut().zip(&tmp[(v + k) * w..(v + k + 1) * w]) {
                *a += x;
            }
        }
        if v > k {
            for (a, &x) in acc.iter_mut().zip(&tmp[(v - k - 1) * w..(v - k) * w]) {
                *a -= x;
            }
        }
        let n = ((v + k + 1).min(h) - v.saturating_sub(k)) as f32;
        for (o, &a) in out[v * w..(v + 1) * w].iter_mut().zip(&acc) {
            *o = a / n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opening_removes_thin_lines_and_keeps_squares() {
        let (w, h) = (20, 10);
        let mut m = vec![0u8; w * h];
        for v in 2..8 {
            for u in 2..8 {
                m[v * w + u] = 1;
            }
            m[v * w + 12] = 1; // a one-pixel line
        }
        let mut tmp = Vec::new();
        open(&mut m, w, h, 3, &mut tmp);
        assert_eq!(m.iter().filter(|&&x| x != 0).count(), 36);
        assert_eq!(m[5 * w + 12], 0);
    }

    #[test]
    fn components_are_eight_connected() {
        let (w, h) = (6, 4);
        #[rustfmt::skip]
        let m = vec![
            1, 0, 0, 0, 1, 1,
            0, 1, 0, 0, 0, 1,
            0, 0, 0, 1, 1, 1,
            1, 1, 0, 0, 0, 0u8,
        ];
        let mut l = Vec::new();
        let mut uf = UnionFind::default();
        assert_eq!(components(&m, w, h, true, &mut l, &mut uf), 3);
        assert_eq!(l[0], l[w + 1]);
        assert_eq!(l[4], l[2 * w + 3]);
        assert_ne!(l[0], l[3 * w]);
        let mut ap = Vec::new();
        area_perimeter(&l, w, h, 3, &mut ap);
        assert_eq!(ap[l[4] as usize], (6, 6));
        let mut l4 = Vec::new();
        assert_eq!(components(&m, w, h, false, &mut l4, &mut uf), 4);
    }

    #[test]
    fn holes_inside_one_region_are_filled_and_gaps_between_two_are_not() {
        let (w, h) = (12, 7);
        let mut r = vec![0u32; w * h];
        for v in 1..6 {
            for u in 1..6 {
                r[v * w + u] = 1; // a 5x5 square with a hole at (3, 3)
            }
            r[v * w + 7] = 2; // two bars around a gap at column 8
            r[v * w + 9] = 3;
        }
        r[3 * w + 3] = 0;
        for v in 1..6 {
            r[v * w + 8] = 0;
        }
        r[w + 8] = 2; // close the gap at both ends
        r[5 * w + 8] = 3;
        let (mut m, mut l, mut uf) = (Vec::new(), Vec::new(), UnionFind::default());
        fill_holes(&mut r, w, h, &mut m, &mut l, &mut uf);
        assert_eq!(r[3 * w + 3], 1);
        assert_eq!(r[3 * w + 8], 0, "bordered by two regions");
        assert_eq!(r[0], 0, "the border stays background");
    }

    #[test]
    fn box_mean_of_a_constant_is_the_constant() {
        let src = vec![2.5f32; 30];
        let (mut i, mut o) = (Vec::new(), Vec::new());
        box_mean(&src, 6, 5, 2, &mut i, &mut o);
        assert!(o.iter().all(|&x| (x - 2.5).abs() < 1e-6));
        // A single 1 in a 5x5 grid: the corner box (3x3 clipped) holds it once.
        let mut one = vec![0f32; 25];
        one[0] = 9.0;
        box_mean(&one, 5, 5, 1, &mut i, &mut o);
        assert!((o[0] - 9.0 / 4.0).abs() < 1e-6);
        assert!((o[6] - 1.0).abs() < 1e-6);
        assert_eq!(o[12], 0.0);
    }
}
