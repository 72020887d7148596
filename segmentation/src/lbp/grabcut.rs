//! GrabCut (Rother, Kolmogorov, Blake, "GrabCut: interactive foreground extraction using
//! iterated graph cuts", SIGGRAPH 2004) inside one candidate's box: the candidate's colour
//! model against the table's, a contrast-sensitive smoothness term, the exact minimum cut,
//! and rounds of re-learning both models from the cut until it settles.

use super::colour::Model;
use super::maxflow::GridCut;

/// Scale from costs in nats to the integer capacities of the graph cut.
const CAPACITY_SCALE: f32 = 16.0;
/// Floor on a model's bin probability.
const FLOOR: f32 = 1e-5;
/// The cut has settled when fewer than this share of the pixels it may move change side.
const SETTLED: f32 = 0.01;

/// What every box's cut reads.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Frame<'a> {
    /// The RGB image.
    pub(crate) rgb: &'a [u8],
    /// Appearance bin of every pixel.
    pub(crate) bins: &'a [u16],
    /// Candidate id of every pixel (0 = none).
    pub(crate) cand: &'a [u32],
    /// Image width.
    pub(crate) width: usize,
    /// The whole image's table model (raw counts are mixed in).
    pub(crate) table: &'a Model,
    /// Weight of the table's shadowed copies.
    pub(crate) shadow: f32,
    /// Smoothness weight (GrabCut's gamma).
    pub(crate) smoothness: f32,
    /// Most rounds.
    pub(crate) rounds: u32,
    /// How far (pixels) the cut may move the candidate's outline.
    pub(crate) reach: u32,
}

/// One box's cut and its buffers, kept from frame to frame.
#[derive(Debug, Default)]
pub(crate) struct BoxCut {
    cut: GridCut,
    fg: Model,
    bg: Model,
    /// Object side of every pixel of the box, row-major.
    pub(crate) inside: Vec<bool>,
    right: Vec<i32>,
    down: Vec<i32>,
    diffs: Vec<[f32; 2]>,
    dist: Vec<u32>,
    state: Vec<u8>,
    free: Vec<u32>,
    fg_held: Model,
    bg_held: Model,
    /// Candidate id.
    pub(crate) label: u32,
    /// Left column, top row, width and height of the box.
    pub(crate) rect: (usize, usize, usize, usize),
}

/// Squared RGB difference of pixels `p` and `q`.
#[inline]
fn diff2(rgb: &[u8], p: usize, q: usize) -> f32 {
    let mut s = 0f32;
    for k in 0..3 {
        let d = f32::from(rgb[3 * p + k]) - f32::from(rgb[3 * q + k]);
        s += d * d;
    }
    s
}

/// A pixel the cut may move.
const FREE: u8 = 0;
/// A pixel held on the object side.
const HELD_IN: u8 = 1;
/// A pixel held on the table side.
const HELD_OUT: u8 = 2;

impl BoxCut {
    /// Sets the box to cut next.
    pub(crate) fn prepare(&mut self, label: u32, rect: (usize, usize, usize, usize)) {
        self.label = label;
        self.rect = rect;
    }

    /// Marks which pixels the cut may move: those within `reach` (city-block) of the
    /// candidate's outline; the box's frame is always table.
    fn band(&mut self, reach: u32) {
        let (_, _, bw, bh) = self.rect;
        let n = bw * bh;
        // Distance to the other side, two passes.
        self.dist.clear();
        self.dist.resize(n, u32::MAX / 2);
        for y in 0..bh {
            for x in 0..bw {
                let i = y * bw + x;
                let me = self.inside[i];
                let mut d = self.dist[i];
                if x > 0 {
                    let j = i - 1;
                    d = d.min(if self.inside[j] != me {
                        1
                    } else {
                        self.dist[j] + 1
                    });
                }
                if y > 0 {
                    let j = i - bw;
                    d = d.min(if self.inside[j] != me {
                        1
                    } else {
                        self.dist[j] + 1
                    });
                }
                self.dist[i] = d;
            }
        }
        for y in (0..bh).rev() {
            for x in (0..bw).rev() {
                let i = y * bw + x;
                let me = self.inside[i];
                let mut d = self.dist[i];
                if x + 1 < bw {
                    let j = i + 1;
                    d = d.min(if self.inside[j] != me {
                        1
                    } else {
                        self.dist[j] + 1
                    });
                }
                if y + 1 < bh {
                    let j = i + bw;
                    d = d.min(if self.inside[j] != me {
                        1
                    } else {
                        self.dist[j] + 1
                    });
                }
                self.dist[i] = d;
            }
        }
        self.state.clear();
        for y in 0..bh {
            for x in 0..bw {
                let i = y * bw + x;
                let frame = x == 0 || y == 0 || x + 1 == bw || y + 1 == bh;
                self.state
                    .push(if frame || (!self.inside[i] && self.dist[i] > reach) {
                        HELD_OUT
                    } else if self.inside[i] && self.dist[i] > reach {
                        HELD_IN
                    } else {
                        FREE
                    });
            }
        }
    }

    /// Learns both models from the current sides: the held pixels', then the free ones';
    /// the table's side also gets the whole image's table at the same weight.
    fn learn(&mut self, f: &Frame<'_>) {
        let (bu, bv, bw, _) = self.rect;
        self.fg.assign(&self.fg_held);
        self.bg.assign(&self.bg_held);
        for &i in &self.free {
            let i = i as usize;
            let b = f.bins[(bv + i / bw) * f.width + bu + i % bw];
            if self.inside[i] {
                self.fg.add(b, 1.0);
            } else {
                self.bg.add_lit(b, 1.0, f.shadow);
            }
        }
        let k = self.bg.total().max(1.0) / f.table.total().max(1.0);
        self.bg.mix(f.table, k);
        self.fg.finish(FLOOR);
        self.bg.finish(FLOOR);
    }

    /// Runs GrabCut in the box; leaves the result in [`BoxCut::inside`].
    pub(crate) fn run(&mut self, f: &Frame<'_>) {
        let (bu, bv, bw, bh) = self.rect;
        let w = f.width;
        let at = |x: usize, y: usize| (bv + y) * w + bu + x;
        self.inside.clear();
        self.inside
            .extend((0..bw * bh).map(|i| f.cand[at(i % bw, i / bw)] == self.label));
        self.band(f.reach);
        // The smoothness term, the same in every round: beta = 1 / (2 <|dI|^2>).
        self.diffs.clear();
        let (mut sum, mut n) = (0f64, 0usize);
        for y in 0..bh {
            for x in 0..bw {
                let p = at(x, y);
                let r = if x + 1 < bw {
                    diff2(f.rgb, p, p + 1)
                } else {
                    0.0
                };
                let d = if y + 1 < bh {
                    diff2(f.rgb, p, p + w)
                } else {
                    0.0
                };
                sum += f64::from(r) + f64::from(d);
                n += usize::from(x + 1 < bw) + usize::from(y + 1 < bh);
                self.diffs.push([r, d]);
            }
        }
        let beta = if sum > 0.0 {
            (n as f64 / (2.0 * sum)) as f32
        } else {
            0.0
        };
        let gamma = f.smoothness * CAPACITY_SCALE;
        let edge = |d2: f32| (gamma * (-beta * d2).exp()) as i32;
        self.right.clear();
        self.right.extend(self.diffs.iter().map(|d| edge(d[0])));
        self.down.clear();
        self.down.extend(self.diffs.iter().map(|d| edge(d[1])));
        // The held pixels' part of both models, the same in every round.
        self.free.clear();
        self.fg_held.clear();
        self.bg_held.clear();
        for (i, &st) in self.state.iter().enumerate() {
            let b = f.bins[at(i % bw, i / bw)];
            match st {
                FREE => self.free.push(i as u32),
                HELD_IN => self.fg_held.add(b, 1.0),
                _ => self.bg_held.add_lit(b, 1.0, f.shadow),
            }
        }
        let free = self.free.len().max(1) as f32;
        // Re-learn both models from a pixel-by-pixel decision until they settle, then cut
        // once with the last ones.
        let mut round = 1;
        loop {
            self.learn(f);
            if round >= f.rounds {
                break;
            }
            round += 1;
            let mut changed = 0usize;
            for &i in &self.free {
                let i = i as usize;
                let b = f.bins[at(i % bw, i / bw)] as usize;
                let s = self.fg.cost[b] < self.bg.cost[b];
                changed += usize::from(self.inside[i] != s);
                self.inside[i] = s;
            }
            if (changed as f32) < SETTLED * free {
                self.learn(f);
                break;
            }
        }
        self.cut.reset(bw, bh);
        for &i in &self.free {
            let i = i as usize;
            let (x, y) = (i % bw, i / bw);
            {
                // Source = object: the source capacity is what a table pixel pays.
                let b = f.bins[at(x, y)] as usize;
                let mut source = (self.bg.cost[b] * CAPACITY_SCALE) as i32;
                let mut sink = (self.fg.cost[b] * CAPACITY_SCALE) as i32;
                // Edges to held pixels become terminal capacities.
                let nbs = [
                    (x > 0).then(|| (i - 1, self.right[i - 1])),
                    (x + 1 < bw).then(|| (i + 1, self.right[i])),
                    (y > 0).then(|| (i - bw, self.down[i - bw])),
                    (y + 1 < bh).then(|| (i + bw, self.down[i])),
                ];
                for (j, e) in nbs.into_iter().flatten() {
                    match self.state[j] {
                        HELD_IN => source += e,
                        HELD_OUT => sink += e,
                        _ => {}
                    }
                }
                self.cut.add_terminal(x, y, source, sink);
                if x + 1 < bw && self.state[i + 1] == FREE {
                    self.cut.set_right(x, y, self.right[i]);
                }
                if y + 1 < bh && self.state[i + bw] == FREE {
                    self.cut.set_down(x, y, self.down[i]);
                }
            }
        }
        self.cut.solve();
        for &i in &self.free {
            let i = i as usize;
            self.inside[i] = self.cut.is_source(i % bw, i / bw);
        }
    }
}
