//! Nearest-rank quantiles, the way every `iolite bench` reports them.

/// The `p`-quantile (0 to 1) of `sorted` (ascending) by nearest rank: the smallest value
/// with at least a share `p` of the values at or below it; NaN when there is none.
pub fn nearest_rank(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = ((p * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// `values` sorted ascending, ready for [`nearest_rank`].
pub fn sorted(values: &[f64]) -> Vec<f64> {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v
}

/// The median and 90th percentile of `values`, nearest rank.
pub fn median_p90(values: &[f64]) -> (f64, f64) {
    let v = sorted(values);
    (nearest_rank(&v, 0.5), nearest_rank(&v, 0.9))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranks_are_nearest() {
        let v = sorted(&[5.0, 1.0, 4.0, 2.0, 3.0]);
        assert_eq!(nearest_rank(&v, 0.5), 3.0);
        assert_eq!(nearest_rank(&v, 0.99), 5.0);
        assert_eq!(nearest_rank(&v, 0.0), 1.0);
        assert!(nearest_rank(&[], 0.5).is_nan());
    }
}
