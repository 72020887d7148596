//! Minimum s-t cut of a 4-connected pixel grid: the Boykov–Kolmogorov max-flow algorithm
//! (two search trees grown from the terminals, reused after each augmentation), specialised
//! to a grid so that a node's arcs are found by arithmetic instead of adjacency lists.
//!
//! Y. Boykov, V. Kolmogorov, "An experimental comparison of min-cut/max-flow algorithms for
//! energy minimization in vision", PAMI 26(9), 2004.

use std::collections::VecDeque;

/// Arc directions: left, right, up, down; `d ^ 1` is the opposite one.
const LEFT: u8 = 0;
const RIGHT: u8 = 1;
const UP: u8 = 2;
const DOWN: u8 = 3;
/// The parent of a node joined to its terminal directly.
const TERMINAL: u8 = 4;
/// No parent (free node or orphan).
const NONE: u8 = 5;

const FREE: u8 = 0;
const SOURCE: u8 = 1;
const SINK: u8 = 2;

/// A grid graph with integer capacities, its buffers kept from cut to cut. The grid is
/// stored with a frame of one node that no arc reaches, so that no step needs a bounds check.
#[derive(Debug, Default)]
pub(crate) struct GridCut {
    /// Padded width.
    w: usize,
    /// Residual terminal capacity: > 0 from the source, < 0 to the sink.
    tcap: Vec<i32>,
    /// Residual capacity of the arc from node `p` in direction `d`, at `4 p + d`.
    cap: Vec<i32>,
    tree: Vec<u8>,
    parent: Vec<u8>,
    ts: Vec<u32>,
    dist: Vec<u32>,
    queued: Vec<bool>,
    active: VecDeque<u32>,
    orphans: VecDeque<u32>,
    time: u32,
    flow: i64,
}

impl GridCut {
    /// Clears the graph to `w x h` nodes with no arcs.
    pub(crate) fn reset(&mut self, w: usize, h: usize) {
        let n = (w + 2) * (h + 2);
        self.w = w + 2;
        self.tcap.clear();
        self.tcap.resize(n, 0);
        self.cap.clear();
        self.cap.resize(4 * n, 0);
        self.tree.clear();
        self.tree.resize(n, FREE);
        self.parent.clear();
        self.parent.resize(n, NONE);
        self.ts.clear();
        self.ts.resize(n, 0);
        self.dist.clear();
        self.dist.resize(n, 0);
        self.queued.clear();
        self.queued.resize(n, false);
        self.active.clear();
        self.orphans.clear();
        self.time = 0;
        self.flow = 0;
    }

    /// The stored index of node (x, y).
    #[inline]
    fn at(&self, x: usize, y: usize) -> usize {
        (y + 1) * self.w + x + 1
    }

    /// Adds terminal capacities to node (x, y): `source` from the source (the cost of
    /// putting it on the sink side), `sink` to the sink (the cost of the source side).
    pub(crate) fn add_terminal(&mut self, x: usize, y: usize, source: i32, sink: i32) {
        let p = self.at(x, y);
        // A common part of both goes through in any cut: only the difference matters.
        let common = source.min(sink);
        self.flow += i64::from(common);
        self.tcap[p] += source - sink;
    }

    /// Sets the capacity of the edge between (x, y) and its right neighbour (both ways).
    pub(crate) fn set_right(&mut self, x: usize, y: usize, c: i32) {
        let p = self.at(x, y);
        self.cap[4 * p + RIGHT as usize] = c;
        self.cap[4 * (p + 1) + LEFT as usize] = c;
    }

    /// Sets the capacity of the edge between (x, y) and the node below (both ways).
    pub(crate) fn set_down(&mut self, x: usize, y: usize, c: i32) {
        let p = self.at(x, y);
        self.cap[4 * p + DOWN as usize] = c;
        self.cap[4 * (p + self.w) + UP as usize] = c;
    }

    /// Whether node (x, y) is on the source side of the minimum cut (after
    /// [`Self::solve`]).
    pub(crate) fn is_source(&self, x: usize, y: usize) -> bool {
        self.tree[self.at(x, y)] == SOURCE
    }

    /// The neighbour of `p` in direction `d` (it exists for every node but the frame's,
    /// which no search reaches: arcs into the frame have no capacity).
    #[inline]
    fn nb(&self, p: usize, d: u8) -> usize {
        match d {
            LEFT => p - 1,
            RIGHT => p + 1,
            UP => p - self.w,
            _ => p + self.w,
        }
    }

    fn activate(&mut self, p: usize) {
        if !self.queued[p] {
            self.queued[p] = true;
            self.active.push_back(p as u32);
        }
    }

    /// Computes the maximum flow; returns its value (including the terminal capacity that
    /// every cut pays).
    pub(crate) fn solve(&mut self) -> i64 {
        self.push_neighbours();
        for p in 0..self.tcap.len() {
            let t = self.tcap[p];
            if t != 0 {
                self.tree[p] = if t > 0 { SOURCE } else { SINK };
                self.parent[p] = TERMINAL;
                self.dist[p] = 1;
                self.ts[p] = 0;
                self.activate(p);
            }
        }
        while let Some((p, d)) = self.grow() {
            self.time += 1;
            self.augment(p, d);
            self.adopt();
        }
        self.flow
    }

    /// Saturates the paths of one arc, source to `p` to a neighbour `q` to sink: cheap,
    /// and in a segmentation most of the flow goes that way.
    fn push_neighbours(&mut self) {
        for p in 0..self.tcap.len() {
            if self.tcap[p] <= 0 {
                continue;
            }
            for d in 0..4u8 {
                let a = 4 * p + d as usize;
                if self.cap[a] <= 0 {
                    continue;
                }
                let q = self.nb(p, d);
                if self.tcap[q] >= 0 {
                    continue;
                }
                let f = self.tcap[p].min(-self.tcap[q]).min(self.cap[a]);
                self.tcap[p] -= f;
                self.tcap[q] += f;
                self.cap[a] -= f;
                self.cap[4 * q + (d ^ 1) as usize] += f;
                self.flow += i64::from(f);
                if self.tcap[p] == 0 {
                    break;
                }
            }
        }
    }

    /// Grows the trees until they touch; returns the arc `(p, d)` joining them, from a
    /// node `p` of either tree.
    fn grow(&mut self) -> Option<(usize, u8)> {
        while let Some(&front) = self.active.front() {
            let p = front as usize;
            let tp = self.tree[p];
            if tp == FREE {
                self.active.pop_front();
                self.queued[p] = false;
                continue;
            }
            for d in 0..4u8 {
                let q = self.nb(p, d);
                let c = if tp == SOURCE {
                    self.cap[4 * p + d as usize]
                } else {
                    self.cap[4 * q + (d ^ 1) as usize]
                };
                if c <= 0 {
                    continue;
                }
                let tq = self.tree[q];
                if tq == FREE {
                    self.tree[q] = tp;
                    self.parent[q] = d ^ 1;
                    self.ts[q] = self.ts[p];
                    self.dist[q] = self.dist[p] + 1;
                    self.activate(q);
                } else if tq != tp {
                    return Some((p, d));
                } else if self.ts[q] <= self.ts[p] && self.dist[q] > self.dist[p] {
                    self.parent[q] = d ^ 1;
                    self.ts[q] = self.ts[p];
                    self.dist[q] = self.dist[p] + 1;
                }
            }
            self.active.pop_front();
            self.queued[p] = false;
        }
        None
    }

    /// Pushes the bottleneck flow along the path through arc `(p, d)`.
    fn augment(&mut self, p: usize, d: u8) {
        let q = self.nb(p, d);
        // (s, t): the joining arc, from the source tree's node to the sink tree's.
        let (s, dir) = if self.tree[p] == SOURCE {
            (p, d)
        } else {
            (q, d ^ 1)
        };
        let t = self.nb(s, dir);
        let mut bottleneck = self.cap[4 * s + dir as usize];
        let mut x = s;
        loop {
            let pd = self.parent[x];
            if pd == TERMINAL {
                bottleneck = bottleneck.min(self.tcap[x]);
                break;
            }
            let y = self.nb(x, pd);
            bottleneck = bottleneck.min(self.cap[4 * y + (pd ^ 1) as usize]);
            x = y;
        }
        x = t;
        loop {
            let pd = self.parent[x];
            if pd == TERMINAL {
                bottleneck = bottleneck.min(-self.tcap[x]);
                break;
            }
            bottleneck = bottleneck.min(self.cap[4 * x + pd as usize]);
            x = self.nb(x, pd);
        }
        self.cap[4 * s + dir as usize] -= bottleneck;
        self.cap[4 * t + (dir ^ 1) as usize] += bottleneck;
        x = s;
        loop {
            let pd = self.parent[x];
            if pd == TERMINAL {
                self.tcap[x] -= bottleneck;
                if self.tcap[x] == 0 {
                    self.parent[x] = NONE;
                    self.orphans.push_back(x as u32);
                }
                break;
            }
            let y = self.nb(x, pd);
            self.cap[4 * y + (pd ^ 1) as usize] -= bottleneck;
            self.cap[4 * x + pd as usize] += bottleneck;
            if self.cap[4 * y + (pd ^ 1) as usize] == 0 {
                self.parent[x] = NONE;
                self.orphans.push_back(x as u32);
            }
            x = y;
        }
        x = t;
        loop {
            let pd = self.parent[x];
            if pd == TERMINAL {
                self.tcap[x] += bottleneck;
                if self.tcap[x] == 0 {
                    self.parent[x] = NONE;
                    self.orphans.push_back(x as u32);
                }
                break;
            }
            let y = self.nb(x, pd);
            self.cap[4 * x + pd as usize] -= bottleneck;
            self.cap[4 * y + (pd ^ 1) as usize] += bottleneck;
            if self.cap[4 * x + pd as usize] == 0 {
                self.parent[x] = NONE;
                self.orphans.push_back(x as u32);
            }
            x = y;
        }
        self.flow += i64::from(bottleneck);
    }

    /// The distance of `q` to its terminal through valid parents, `None` if its chain
    /// ends at an orphan. Marks the chain with the current time.
    fn origin_dist(&mut self, q: usize) -> Option<u32> {
        let mut x = q;
        let mut steps = 0u32;
        let found;
        loop {
            if self.ts[x] == self.time {
                found = self.dist[x] + steps;
                break;
            }
            match self.parent[x] {
                TERMINAL => {
                    found = steps + 1;
                    self.ts[x] = self.time;
                    self.dist[x] = 1;
                    break;
                }
                NONE => return None,
                pd => {
                    x = self.nb(x, pd);
                    steps += 1;
                }
            }
        }
        // Stamp the chain so later searches stop early.
        let mut d = found;
        let mut x = q;
        while self.ts[x] != self.time {
            self.ts[x] = self.time;
            self.dist[x] = d;
            d -= 1;
            x = self.nb(x, self.parent[x]);
        }
        Some(found)
    }

    /// The residual capacity of the edge that would make neighbour `q` (in direction `d` of
    /// `p`) the parent of `p` in tree `tp`: from `q` to `p` in the source tree, from `p` to `q`
    /// in the sink tree.
    fn cap_towards(&self, p: usize, q: usize, d: u8, tp: u8) -> i32 {
        if tp == SOURCE {
            self.cap[4 * q + (d ^ 1) as usize]
        } else {
            self.cap[4 * p + d as usize]
        }
    }

    /// Finds new parents for the orphans, or frees them.
    fn adopt(&mut self) {
        while let Some(o) = self.orphans.pop_front() {
            let p = o as usize;
            let tp = self.tree[p];
            let mut best: Option<(u8, u32)> = None;
            for d in 0..4u8 {
                let q = self.nb(p, d);
                if self.tree[q] != tp {
                    continue;
                }
                let c = self.cap_towards(p, q, d, tp);
                if c <= 0 {
                    continue;
                }
                if let Some(dq) = self.origin_dist(q)
                    && best.is_none_or(|(_, b)| dq < b)
                {
                    best = Some((d, dq));
                }
            }
            if let Some((d, dq)) = best {
                self.parent[p] = d;
                self.ts[p] = self.time;
                self.dist[p] = dq + 1;
                continue;
            }
            for d in 0..4u8 {
                let q = self.nb(p, d);
                if self.tree[q] != tp {
                    continue;
                }
                let c = self.cap_towards(p, q, d, tp);
                if c > 0 {
                    self.activate(q);
                }
                let pq = self.parent[q];
                if pq != TERMINAL && pq != NONE && self.nb(q, pq) == p {
                    self.parent[q] = NONE;
                    self.orphans.push_back(q as u32);
                }
            }
            self.tree[p] = FREE;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng, rngs::StdRng};

    /// The cost of a labelling: terminal costs plus cut edges.
    fn energy(
        w: usize,
        h: usize,
        t: &[(i32, i32)],
        right: &[i32],
        down: &[i32],
        src: &[bool],
    ) -> i64 {
        let mut e = 0i64;
        for p in 0..w * h {
            e += i64::from(if src[p] { t[p].1 } else { t[p].0 });
            if p % w + 1 < w && src[p] != src[p + 1] {
                e += i64::from(right[p]);
            }
            if p + w < w * h && src[p] != src[p + w] {
                e += i64::from(down[p]);
            }
        }
        e
    }

    #[test]
    fn the_cut_is_minimal_on_small_random_grids() {
        let mut rng = StdRng::seed_from_u64(7);
        let mut g = GridCut::default();
        for _ in 0..200 {
            let (w, h) = (rng.random_range(1..=4), rng.random_range(1..=4));
            let n = w * h;
            let t: Vec<(i32, i32)> = (0..n)
                .map(|_| (rng.random_range(0..20), rng.random_range(0..20)))
                .collect();
            let right: Vec<i32> = (0..n).map(|_| rng.random_range(0..10)).collect();
            let down: Vec<i32> = (0..n).map(|_| rng.random_range(0..10)).collect();
            g.reset(w, h);
            for p in 0..n {
                let (x, y) = (p % w, p / w);
                g.add_terminal(x, y, t[p].0, t[p].1);
                if x + 1 < w {
                    g.set_right(x, y, right[p]);
                }
                if y + 1 < h {
                    g.set_down(x, y, down[p]);
                }
            }
            let flow = g.solve();
            let src: Vec<bool> = (0..n).map(|p| g.is_source(p % w, p / w)).collect();
            let cut = energy(w, h, &t, &right, &down, &src);
            let best = (0..1u32 << n)
                .map(|m| {
                    let s: Vec<bool> = (0..n).map(|p| m >> p & 1 == 1).collect();
                    energy(w, h, &t, &right, &down, &s)
                })
                .min()
                .unwrap();
            assert_eq!(cut, best, "{w}x{h}");
            assert_eq!(flow, best, "max flow = min cut");
        }
    }
}
