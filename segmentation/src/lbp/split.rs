//! Splitting a foreground region that holds several touching objects: Felzenszwalb–
//! Huttenlocher graph-based merging ("Efficient graph-based image segmentation", IJCV 59(2),
//! 2004) on the region adjacency graph of small cells, each described by its colour
//! histogram, then merging of the resulting regions whose whole histograms agree.
//!
//! A printed or woven object mixes a few colours everywhere on its surface; two objects
//! touch along one line. Histograms over cells and regions see the first as one texture,
//! the pixel-to-pixel differences an edge detector sees cannot.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use super::colour::{COARSE, coarse};
use super::regions::UnionFind;

/// Cells are `CELL x CELL` pixels.
const CELL: usize = 6;
/// Bins of the histograms used here: coarse chromaticity.
const HBINS: usize = COARSE;

/// Knobs of the split.
#[derive(Debug, Clone, Copy)]
pub(crate) struct SplitOptions {
    /// FH's `k`: how much larger than its internal difference an edge to a region of one
    /// pixel may be and still join it, falling as 1 / size.
    pub(crate) k: f32,
    /// Regions whose histograms are closer than this (1 - Bhattacharyya coefficient) merge.
    pub(crate) merge: f32,
    /// Regions smaller than this (pixels) join the neighbour they share most border with.
    pub(crate) min_size: u32,
}

/// Buffers of the split, kept from frame to frame.
#[derive(Debug, Default)]
pub(crate) struct Splitter {
    sp: Vec<u32>,
    hist: Vec<f32>,
    size: Vec<u32>,
    owner: Vec<u32>,
    edges: Vec<(u32, u32, u32)>,
    weighted: Vec<(f32, u32, u32)>,
    uf: UnionFind,
    internal: Vec<f32>,
    rhist: Vec<f32>,
    adj: Vec<Vec<(u32, u32)>>,
}

/// 1 - the Bhattacharyya coefficient of two histograms with totals `na`, `nb`.
fn distance(a: &[f32], na: f32, b: &[f32], nb: f32) -> f32 {
    let bc: f32 = a.iter().zip(b).map(|(x, y)| (x * y).sqrt()).sum();
    1.0 - bc / (na * nb).sqrt().max(1e-6)
}

impl Splitter {
    /// Splits every region of `regions` (0 = background) into objects; region ids are
    /// rewritten (still 0 for the background). Returns the largest id used.
    pub(crate) fn split(
        &mut self,
        regions: &mut [u32],
        bins: &[u16],
        w: usize,
        h: usize,
        opt: SplitOptions,
    ) -> u32 {
        let (cw, ch) = (w.div_ceil(CELL), h.div_ceil(CELL));
        // Superpixels: one per (cell, region) present.
        self.sp.clear();
        self.sp.resize(w * h, u32::MAX);
        self.owner.clear();
        let mut n = 0u32;
        for cv in 0..ch {
            for cu in 0..cw {
                let first = n;
                for v in cv * CELL..((cv + 1) * CELL).min(h) {
                    for u in cu * CELL..((cu + 1) * CELL).min(w) {
                        let p = v * w + u;
                        let r = regions[p];
                        if r == 0 {
                            continue;
                        }
                        let id = (first..n)
                            .find(|&s| self.owner[s as usize] == r)
                            .unwrap_or_else(|| {
                                self.owner.push(r);
                                n += 1;
                                n - 1
                            });
                        self.sp[p] = id;
                    }
                }
            }
        }
        let n = n as usize;
        self.hist.clear();
        self.hist.resize(n * HBINS, 0.0);
        self.size.clear();
        self.size.resize(n, 0);
        for (p, &s) in self.sp.iter().enumerate() {
            if s != u32::MAX {
                self.hist[s as usize * HBINS + coarse(bins[p])] += 1.0;
                self.size[s as usize] += 1;
            }
        }
        // Adjacency, with the number of pixel pairs along each shared border.
        self.edges.clear();
        for v in 0..h {
            for u in 0..w {
                let p = v * w + u;
                let a = self.sp[p];
                if a == u32::MAX {
                    continue;
                }
                for q in [(u + 1 < w).then_some(p + 1), (v + 1 < h).then_some(p + w)]
                    .into_iter()
                    .flatten()
                {
                    let b = self.sp[q];
                    if b != u32::MAX && b != a && self.owner[a as usize] == self.owner[b as usize] {
                        self.edges.push((a.min(b), a.max(b), 1));
                    }
                }
            }
        }
        self.edges.sort_unstable();
        self.edges.dedup_by(|next, kept| {
            if (next.0, next.1) == (kept.0, kept.1) {
                kept.2 += next.2;
                true
            } else {
                false
            }
        });
        // FH on the cells.
        self.weighted.clear();
        for &(a, b, _) in &self.edges {
            let (ia, ib) = (a as usize * HBINS, b as usize * HBINS);
            let d = distance(
                &self.hist[ia..ia + HBINS],
                self.size[a as usize] as f32,
                &self.hist[ib..ib + HBINS],
                self.size[b as usize] as f32,
            );
            self.weighted.push((d, a, b));
        }
        self.weighted
            .sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then((x.1, x.2).cmp(&(y.1, y.2))));
        self.uf.reset(n);
        self.internal.clear();
        self.internal.resize(n, 0.0);
        // Pixel sizes of the sets, kept at the roots.
        let mut pixels: Vec<u32> = self.size.clone();
        for &(d, a, b) in &self.weighted {
            let (ra, rb) = (self.uf.find(a), self.uf.find(b));
            if ra == rb {
                continue;
            }
            let ta = self.internal[ra as usize] + opt.k / pixels[ra as usize] as f32;
            let tb = self.internal[rb as usize] + opt.k / pixels[rb as usize] as f32;
            if d <= ta.min(tb) {
                let r = self.uf.union(ra, rb);
                pixels[r as usize] = pixels[ra as usize] + pixels[rb as usize];
                self.internal[r as usize] = d;
            }
        }
        self.merge_regions(n, opt, &mut pixels);
        // Final ids: one per root, 1-based.
        let mut ids = vec![0u32; n];
        let mut next = 0u32;
        for s in 0..n as u32 {
            let r = self.uf.find(s) as usize;
            if ids[r] == 0 {
                next += 1;
                ids[r] = next;
            }
        }
        for (p, r) in regions.iter_mut().enumerate() {
            let s = self.sp[p];
            *r = if s == u32::MAX {
                0
            } else {
                ids[self.uf.find(s) as usize]
            };
        }
        next
    }

    /// Merges FH's regions: adjacent ones with close histograms, most alike first, then
    /// tiny ones into the neighbour they share most border with.
    fn merge_regions(&mut self, n: usize, opt: SplitOptions, pixels: &mut [u32]) {
        // Region histograms and adjacency (with border lengths) at the roots.
        self.rhist.clear();
        self.rhist.resize(n * HBINS, 0.0);
        for s in 0..n {
            let r = self.uf.find(s as u32) as usize;
            for k in 0..HBINS {
                self.rhist[r * HBINS + k] += self.hist[s * HBINS + k];
            }
        }
        self.adj.iter_mut().for_each(Vec::clear);
        self.adj.resize_with(n, Vec::new);
        for &(a, b, len) in &self.edges {
            let (ra, rb) = (self.uf.find(a), self.uf.find(b));
            if ra != rb {
                self.adj[ra as usize].push((rb, len));
                self.adj[rb as usize].push((ra, len));
            }
        }
        for list in &mut self.adj {
            sum_duplicates(list);
        }
        let mut heap = BinaryHeap::new();
        let dist = |rh: &[f32], pixels: &[u32], a: u32, b: u32| {
            let (ia, ib) = (a as usize * HBINS, b as usize * HBINS);
            distance(
                &rh[ia..ia + HBINS],
                pixels[a as usize] as f32,
                &rh[ib..ib + HBINS],
                pixels[b as usize] as f32,
            )
        };
        for a in 0..n as u32 {
            for &(b, _) in &self.adj[a as usize] {
                if a < b {
                    let d = dist(&self.rhist, pixels, a, b);
                    if d < opt.merge {
                        heap.push(Reverse((
                            Ordered(d),
                            a,
                            b,
                            pixels[a as usize],
                            pixels[b as usize],
                        )));
                    }
                }
            }
        }
        // Most alike first; an entry is stale once either side has grown.
        while let Some(Reverse((_, a, b, sa, sb))) = heap.pop() {
            if self.uf.find(a) != a || self.uf.find(b) != b {
                continue;
            }
            if pixels[a as usize] != sa || pixels[b as usize] != sb {
                continue;
            }
            let r = self.join(a, b, pixels);
            for i in 0..self.adj[r as usize].len() {
                let x = self.adj[r as usize][i].0;
                let d = dist(&self.rhist, pixels, r, x);
                if d < opt.merge {
                    let (lo, hi) = (r.min(x), r.max(x));
                    heap.push(Reverse((
                        Ordered(d),
                        lo,
                        hi,
                        pixels[lo as usize],
                        pixels[hi as usize],
                    )));
                }
            }
        }
        // Tiny regions, smallest first, into their longest-border neighbour.
        loop {
            let tiny = (0..n as u32)
                .filter(|&r| {
                    self.uf.find(r) == r
                        && pixels[r as usize] < opt.min_size
                        && !self.adj[r as usize].is_empty()
                })
                .min_by_key(|&r| (pixels[r as usize], r));
            let Some(t) = tiny else { break };
            let best = self.adj[t as usize]
                .iter()
                .max_by_key(|&&(x, len)| (len, std::cmp::Reverse(x)))
                .map(|&(x, _)| x);
            if let Some(x) = best {
                self.join(t, x, pixels);
            }
        }
    }

    /// Joins regions `a` and `b` (roots): their sizes, histograms and adjacency go to the
    /// new root, which is returned.
    fn join(&mut self, a: u32, b: u32, pixels: &mut [u32]) -> u32 {
        let r = self.uf.union(a, b);
        let other = if r == a { b } else { a };
        pixels[r as usize] = pixels[a as usize] + pixels[b as usize];
        let (ri, oi) = (r as usize * HBINS, other as usize * HBINS);
        for k in 0..HBINS {
            self.rhist[ri + k] += self.rhist[oi + k];
        }
        let mut merged = std::mem::take(&mut self.adj[other as usize]);
        merged.append(&mut self.adj[r as usize]);
        merged.retain(|&(x, _)| x != a && x != b);
        sum_duplicates(&mut merged);
        for &(x, len) in &merged {
            let list = &mut self.adj[x as usize];
            list.retain(|&(y, _)| y != a && y != b);
            list.push((r, len));
        }
        self.adj[r as usize] = merged;
        r
    }
}

/// Sorts `(neighbour, border length)` pairs and sums those of one neighbour.
fn sum_duplicates(list: &mut Vec<(u32, u32)>) {
    list.sort_unstable();
    list.dedup_by(|next, kept| {
        if next.0 == kept.0 {
            kept.1 += next.1;
            true
        } else {
            false
        }
    });
}

/// An `f32` ordered by `total_cmp`, for the heap.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Ordered(f32);

impl Eq for Ordered {}

impl PartialOrd for Ordered {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Ord for Ordered {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}
