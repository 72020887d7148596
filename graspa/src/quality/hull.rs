//! Quickhull in six dimensions, reduced to what the grasp measures need: the signed distance
//! from the origin to the nearest facet hyperplane of the convex hull of a wrench set.
//!
//! Why not `chull`: chull 0.2.4 computes facet normals by cofactor expansion and only has
//! determinants up to 4x4; in 6D it panics (`not implemented: matrix size should be less than 4
//! dim`). This file is a plain beneath-beyond quickhull on `[f64; 6]` points:
//!
//! - the initial simplex is picked greedily (each new vertex the farthest point from the affine
//!   hull of the previous ones), so its centroid is well inside the hull and serves as the
//!   interior point that orients every facet;
//! - facets keep their 6 vertices, unit outward normal, offset and the neighbour across each
//!   ridge (the neighbour opposite vertex `k` shares every vertex but the `k`-th);
//! - each facet's hyperplane is computed from its own vertices (Gram-Schmidt on the 5 edge
//!   vectors, then the direction to the interior point with that span projected out), not
//!   taken from the hull library;
//! - the input is joggled by a deterministic relative noise of [`JOGGLE`] (qhull's `QJ`), which
//!   puts coplanar wrench sets (all contacts of a flat pad share their force directions) in
//!   general position: the offsets move by about that much, far below what a grasp score
//!   resolves.

use rustc_hash::FxHashMap;

/// Dimension of a wrench.
pub(crate) const D: usize = 6;

/// A point of wrench space: force (3) then scaled torque (3).
pub(crate) type W6 = [f64; D];

/// Relative amplitude of the joggle applied to the input (times the largest coordinate).
const JOGGLE: f64 = 1e-8;

/// A point counts as above a facet when it is farther than this (times the largest
/// coordinate) from its hyperplane.
const ABOVE: f64 = 1e-12;

/// Facets the hull may reach before it gives up (a runaway on pathological input).
const MAX_FACETS: usize = 2_000_000;

/// Why no hull came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum HullError {
    /// Fewer than 7 points, or all points in a hyperplane (a lower-dimensional set): no 6D hull.
    #[error("the wrenches span fewer than 6 dimensions")]
    Degenerate,
    /// A facet came out with a degenerate hyperplane (round-off beyond the joggle).
    #[error("round-off: a degenerate facet came out of the hull")]
    Precision,
    /// The hull grew past the facet limit, or there are 2^25 points or more.
    #[error("the hull is too large (over {MAX_FACETS} facets, or 2^25 points or more)")]
    TooLarge,
}

/// What the hull says about the origin.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct HullSummary {
    /// The smallest facet offset: positive, the radius of the largest origin-centred ball inside
    /// the hull; zero or negative, the origin is on or outside the hull.
    pub min_offset: f64,
    /// Facets of the final hull.
    pub facets: usize,
    /// Facets created on the way (the cost).
    pub created: usize,
}

struct Facet {
    v: [u32; D],
    n: W6,
    off: f64,
    nb: [u32; D],
    outside: Vec<u32>,
    alive: bool,
}

fn dot(a: &W6, b: &W6) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn sub(a: &W6, b: &W6) -> W6 {
    std::array::from_fn(|i| a[i] - b[i])
}

/// Projects out an orthonormal basis from `e` (twice, for round-off), in place.
fn project_out(e: &mut W6, basis: &[W6]) {
    for _ in 0..2 {
        for q in basis {
            let c = dot(e, q);
            for (x, y) in e.iter_mut().zip(q) {
                *x -= c * y;
            }
        }
    }
}

/// Projects out an orthonormal basis from `e` once (modified Gram-Schmidt).
fn project_once(e: &mut W6, basis: &[W6]) {
    for q in basis {
        let c = dot(e, q);
        for (x, y) in e.iter_mut().zip(q) {
            *x -= c * y;
        }
    }
}

fn norm(e: &W6) -> f64 {
    dot(e, e).sqrt()
}

/// The hyperplane through the facet's vertices, its normal pointing away from `interior`.
fn hyperplane(pts: &[W6], v: &[u32; D], interior: &W6) -> Option<(W6, f64)> {
    let o = &pts[v[0] as usize];
    let mut basis: Vec<W6> = Vec::with_capacity(D - 1);
    for &i in &v[1..] {
        let mut e = sub(&pts[i as usize], o);
        let len = norm(&e);
        project_once(&mut e, &basis);
        let r = norm(&e);
        if r <= 1e-14 * len.max(1e-300) || r == 0.0 {
            return None;
        }
        basis.push(e.map(|x| x / r));
    }
    let mut w = sub(o, interior);
    project_out(&mut w, &basis);
    let len = norm(&w);
    if len.is_nan() || len <= 0.0 {
        return None;
    }
    let n = w.map(|x| x / len);
    Some((n, dot(&n, o)))
}

/// Bits of a point index in a packed ridge key: five indices fit one `u128`.
const INDEX_BITS: u32 = 25;

/// A ridge (five point indices, sorted) packed into one integer, a cheap hash key.
fn ridge_key(sorted: &[u32; D - 1]) -> u128 {
    sorted
        .iter()
        .fold(0u128, |k, &i| (k << INDEX_BITS) | u128::from(i))
}

/// A small deterministic generator for the joggle (splitmix64).
struct SplitMix(u64);

impl SplitMix {
    fn next_unit(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// The greedy initial simplex: 7 indices, or `None` when the points are lower-dimensional.
fn initial_simplex(pts: &[W6], tol: f64) -> Option<[u32; D + 1]> {
    let mut chosen: Vec<u32> = Vec::with_capacity(D + 1);
    let first = (0..pts.len())
        .max_by(|&a, &b| pts[a][0].total_cmp(&pts[b][0]))
        .unwrap_or(0);
    chosen.push(first as u32);
    let o = pts[first];
    let mut basis: Vec<W6> = Vec::with_capacity(D);
    while chosen.len() < D + 1 {
        let mut best = (0usize, -1.0f64);
        for (i, p) in pts.iter().enumerate() {
            let mut e = sub(p, &o);
            project_out(&mut e, &basis);
            let d = norm(&e);
            if d > best.1 {
                best = (i, d);
            }
        }
        if best.1 <= tol {
            return None;
        }
        let mut e = sub(&pts[best.0], &o);
        project_out(&mut e, &basis);
        let r = norm(&e);
        basis.push(e.map(|x| x / r));
        chosen.push(best.0 as u32);
    }
    let mut out = [0u32; D + 1];
    out.copy_from_slice(&chosen);
    Some(out)
}

/// The convex hull of `points` (6D), summarised by its smallest facet offset from the origin.
///
/// # Errors
/// [`HullError::Degenerate`] for fewer than 7 points or a lower-dimensional set,
/// [`HullError::Precision`] or [`HullError::TooLarge`] when the construction fails.
pub(crate) fn hull_min_offset(points: &[W6]) -> Result<HullSummary, HullError> {
    if points.len() < D + 1 || points.iter().flatten().any(|x| !x.is_finite()) {
        return Err(HullError::Degenerate);
    }
    if points.len() >= 1 << INDEX_BITS {
        return Err(HullError::TooLarge);
    }
    let scale = points
        .iter()
        .flatten()
        .fold(0.0f64, |m, x| m.max(x.abs()))
        .max(1e-300);
    // Dimension test before the joggle, so that a flat set is reported as flat.
    let simplex = initial_simplex(points, 1e-9 * scale).ok_or(HullError::Degenerate)?;
    let mut rng = SplitMix(0x5EED_0F6D_4855_u64);
    let pts: Vec<W6> = points
        .iter()
        .map(|p| p.map(|x| x + JOGGLE * scale * rng.next_unit()))
        .collect();
    let eps = ABOVE * scale;

    let mut interior = [0.0; D];
    for &i in &simplex {
        for (c, x) in interior.iter_mut().zip(&pts[i as usize]) {
            *c += x / (D + 1) as f64;
        }
    }

    let mut facets: Vec<Facet> = Vec::with_capacity(64);
    for f in 0..=D {
        let mut v = [0u32; D];
        let mut nb = [0u32; D];
        let mut k = 0;
        for (g, &sg) in simplex.iter().enumerate() {
            if g != f {
                v[k] = sg;
                nb[k] = g as u32;
                k += 1;
            }
        }
        let (n, off) = hyperplane(&pts, &v, &interior).ok_or(HullError::Precision)?;
        facets.push(Facet {
            v,
            n,
            off,
            nb,
            outside: Vec::new(),
            alive: true,
        });
    }
    let mut in_simplex = vec![false; pts.len()];
    for &i in &simplex {
        in_simplex[i as usize] = true;
    }
    for (i, p) in pts.iter().enumerate() {
        if in_simplex[i] {
            continue;
        }
        if let Some(f) = facets.iter_mut().find(|f| dot(&f.n, p) - f.off > eps) {
            f.outside.push(i as u32);
        }
    }

    let mut work: Vec<u32> = (0..=D as u32).collect();
    // Per facet: the iteration that last looked at it, and whether it was visible then.
    let mut seen: Vec<u32> = vec![0; facets.len()];
    let mut visible_flag: Vec<bool> = vec![false; facets.len()];
    let mut iteration: u32 = 0;
    let mut visible: Vec<u32> = Vec::new();
    let mut new_ids: Vec<u32> = Vec::new();
    let mut ridges: FxHashMap<u128, (u32, usize)> = FxHashMap::default();

    while let Some(fid) = work.pop() {
        let f = &facets[fid as usize];
        if !f.alive || f.outside.is_empty() {
            continue;
        }
        // The farthest outside point.
        let (apex, _) = f
            .outside
            .iter()
            .map(|&i| (i, dot(&f.n, &pts[i as usize]) - f.off))
            .fold(
                (u32::MAX, f64::NEG_INFINITY),
                |b, c| if c.1 > b.1 { c } else { b },
            );
        let p = pts[apex as usize];
        iteration += 1;

        // Visible set by flood fill from fid.
        visible.clear();
        visible.push(fid);
        seen[fid as usize] = iteration;
        visible_flag[fid as usize] = true;
        let mut head = 0;
        while head < visible.len() {
            let g = visible[head] as usize;
            head += 1;
            for k in 0..D {
                let h = facets[g].nb[k] as usize;
                if seen[h] == iteration {
                    continue;
                }
                seen[h] = iteration;
                let vis = dot(&facets[h].n, &p) - facets[h].off > eps;
                visible_flag[h] = vis;
                if vis {
                    visible.push(h as u32);
                }
            }
        }

        // New facets on the horizon ridges.
        new_ids.clear();
        ridges.clear();
        for &g in &visible {
            let g = g as usize;
            for k in 0..D {
                let h = facets[g].nb[k] as usize;
                if visible_flag[h] && seen[h] == iteration {
                    continue;
                }
                let mut v = facets[g].v;
                v[k] = apex;
                let (n, off) = hyperplane(&pts, &v, &interior).ok_or(HullError::Precision)?;
                let id = facets.len() as u32;
                let mut nb = [u32::MAX; D];
                nb[k] = h as u32;
                // The horizon neighbour now sees the new facet where it saw g.
                if let Some(slot) = facets[h].nb.iter_mut().find(|s| **s == g as u32) {
                    *slot = id;
                }
                facets.push(Facet {
                    v,
                    n,
                    off,
                    nb,
                    outside: Vec::new(),
                    alive: true,
                });
                seen.push(0);
                visible_flag.push(false);
                new_ids.push(id);
                // Pair the ridges through the apex with the other new facets.
                for m in 0..D {
                    if m == k {
                        continue;
                    }
                    let mut key = [0u32; D - 1];
                    let mut j = 0;
                    for (q, &x) in v.iter().enumerate() {
                        if q != m {
                            key[j] = x;
                            j += 1;
                        }
                    }
                    key.sort_unstable();
                    match ridges.remove(&ridge_key(&key)) {
                        Some((other, slot)) => {
                            facets[id as usize].nb[m] = other;
                            facets[other as usize].nb[slot] = id;
                        }
                        None => {
                            ridges.insert(ridge_key(&key), (id, m));
                        }
                    }
                }
            }
        }
        if !ridges.is_empty() || new_ids.len() < D {
            return Err(HullError::Precision);
        }
        if facets.len() > MAX_FACETS {
            return Err(HullError::TooLarge);
        }

        // Hand the orphaned outside points to the new facets.
        for &g in &visible {
            let g = g as usize;
            let orphans = std::mem::take(&mut facets[g].outside);
            facets[g].alive = false;
            for q in orphans {
                if q == apex {
                    continue;
                }
                let pq = &pts[q as usize];
                for &nid in &new_ids {
                    let nf = &mut facets[nid as usize];
                    if dot(&nf.n, pq) - nf.off > eps {
                        nf.outside.push(q);
                        break;
                    }
                }
            }
        }
        work.extend(
            new_ids
                .iter()
                .copied()
                .filter(|&i| !facets[i as usize].outside.is_empty()),
        );
    }

    let alive = facets.iter().filter(|f| f.alive);
    let min_offset = alive.clone().map(|f| f.off).fold(f64::INFINITY, f64::min);
    Ok(HullSummary {
        min_offset,
        facets: alive.count(),
        created: facets.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube() -> Vec<W6> {
        (0..64u32)
            .map(|m| std::array::from_fn(|i| if m >> i & 1 == 1 { 1.0 } else { -1.0 }))
            .collect()
    }

    #[test]
    fn hypercube_has_unit_inradius() {
        let h = hull_min_offset(&cube()).unwrap();
        assert!((h.min_offset - 1.0).abs() < 1e-6, "{h:?}");
    }

    #[test]
    fn cross_polytope_inradius_is_one_over_sqrt6() {
        // The facets of conv{±e_i} are the 64 hyperplanes sum(s_i x_i) = 1, at 1/sqrt(6).
        let mut pts = Vec::new();
        for i in 0..D {
            for s in [-1.0, 1.0] {
                let mut p = [0.0; D];
                p[i] = s;
                pts.push(p);
            }
        }
        let h = hull_min_offset(&pts).unwrap();
        assert!((h.min_offset - 1.0 / 6f64.sqrt()).abs() < 1e-6, "{h:?}");
        assert_eq!(h.facets, 64);
    }

    #[test]
    fn shifted_cube_reports_the_origin_outside() {
        let pts: Vec<W6> = cube()
            .into_iter()
            .map(|mut p| {
                p[2] += 1.5;
                p
            })
            .collect();
        let h = hull_min_offset(&pts).unwrap();
        assert!((h.min_offset + 0.5).abs() < 1e-6, "{h:?}");
    }

    #[test]
    fn flat_sets_are_degenerate() {
        let pts: Vec<W6> = cube()
            .into_iter()
            .map(|mut p| {
                p[5] = 0.0;
                p
            })
            .collect();
        assert_eq!(hull_min_offset(&pts), Err(HullError::Degenerate));
        assert_eq!(hull_min_offset(&cube()[..6]), Err(HullError::Degenerate));
    }

    #[test]
    fn random_points_all_lie_inside_and_offset_matches_brute_force() {
        let mut rng = SplitMix(7);
        let pts: Vec<W6> = (0..14)
            .map(|_| std::array::from_fn(|_| rng.next_unit()))
            .collect();
        let h = hull_min_offset(&pts).unwrap();
        // Brute force: every 6-subset whose hyperplane has all points on one side is a facet.
        let n = pts.len();
        let mut best = f64::INFINITY;
        let mut idx = [0usize; D];
        fn rec(
            pts: &[W6],
            start: usize,
            depth: usize,
            idx: &mut [usize; D],
            best: &mut f64,
            n: usize,
        ) {
            if depth == D {
                let v: [u32; D] = idx.map(|i| i as u32);
                // Orient with the centroid of all points (inside the hull).
                let mut c = [0.0; D];
                for p in pts {
                    for (a, b) in c.iter_mut().zip(p) {
                        *a += b / pts.len() as f64;
                    }
                }
                if let Some((nrm, off)) = hyperplane(pts, &v, &c)
                    && pts.iter().all(|p| dot(&nrm, p) <= off + 1e-9)
                {
                    *best = best.min(off);
                }
                return;
            }
            for i in start..n {
                idx[depth] = i;
                rec(pts, i + 1, depth + 1, idx, best, n);
            }
        }
        rec(&pts, 0, 0, &mut idx, &mut best, n);
        assert!(
            (h.min_offset - best).abs() < 1e-6,
            "{} vs {best}",
            h.min_offset
        );
    }
}
