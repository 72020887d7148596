//! Pairing messages of different parts by time stamp.
//!
//! Both functions take stamps sorted in non-decreasing order (as recorded) and use binary
//! search. With unsorted stamps or NaNs they return an unspecified index, never panic.

/// The index of the stamp nearest to `t`.
///
/// `None` if `stamps` is empty or `t` is NaN. If several stamps are equally near (`t` half
/// way between two, or repeated stamps) the lowest index wins.
pub fn nearest(stamps: &[f64], t: f64) -> Option<usize> {
    if stamps.is_empty() || t.is_nan() {
        return None;
    }
    // First index whose stamp is not below t.
    let after = stamps.partition_point(|&s| s < t);
    let best = if after == 0 {
        0
    } else if after == stamps.len() {
        after - 1
    } else {
        let below = t - stamps[after - 1];
        let above = stamps[after] - t;
        if above < below { after } else { after - 1 }
    };
    // The first of a run of equal stamps.
    let value = stamps[best];
    Some(stamps[..best].partition_point(|&s| s < value))
}

/// The index of the latest stamp at or before `t`.
///
/// `None` if `stamps` is empty, `t` is NaN or every stamp is after `t`. Among repeated
/// stamps the last one wins (the latest message recorded at that time).
pub fn latest_at_or_before(stamps: &[f64], t: f64) -> Option<usize> {
    if t.is_nan() {
        return None;
    }
    stamps.partition_point(|&s| s <= t).checked_sub(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_edge_cases() {
        assert_eq!(nearest(&[], 1.0), None);
        assert_eq!(nearest(&[1.0], f64::NAN), None);
        assert_eq!(nearest(&[5.0], -100.0), Some(0));
        assert_eq!(nearest(&[5.0], 100.0), Some(0));
        let s = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(nearest(&s, 0.0), Some(0));
        assert_eq!(nearest(&s, 1.0), Some(0));
        assert_eq!(nearest(&s, 2.9), Some(1));
        assert_eq!(nearest(&s, 3.1), Some(2));
        assert_eq!(nearest(&s, 4.0), Some(2));
        assert_eq!(nearest(&s, 9.0), Some(3));
        assert_eq!(nearest(&s, f64::INFINITY), Some(3));
        assert_eq!(nearest(&s, f64::NEG_INFINITY), Some(0));
        // Half way: the earlier one.
        assert_eq!(nearest(&s, 3.0), Some(1));
        assert_eq!(nearest(&s, 1.5), Some(0));
        // Repeated stamps: the first of them.
        let r = [1.0, 2.0, 2.0, 2.0, 3.0];
        assert_eq!(nearest(&r, 2.0), Some(1));
        assert_eq!(nearest(&r, 2.2), Some(1));
        assert_eq!(nearest(&r, 1.9), Some(1));
        assert_eq!(nearest(&r, 2.5), Some(1));
        assert_eq!(nearest(&r, 2.6), Some(4));
        assert_eq!(nearest(&[2.0, 2.0], 5.0), Some(0));
    }

    #[test]
    fn latest_at_or_before_edge_cases() {
        assert_eq!(latest_at_or_before(&[], 1.0), None);
        assert_eq!(latest_at_or_before(&[1.0], f64::NAN), None);
        let s = [1.0, 2.0, 4.0, 8.0];
        assert_eq!(latest_at_or_before(&s, 0.5), None);
        assert_eq!(latest_at_or_before(&s, 1.0), Some(0));
        assert_eq!(latest_at_or_before(&s, 3.999), Some(1));
        assert_eq!(latest_at_or_before(&s, 4.0), Some(2));
        assert_eq!(latest_at_or_before(&s, 100.0), Some(3));
        let r = [1.0, 2.0, 2.0, 2.0, 3.0];
        assert_eq!(latest_at_or_before(&r, 2.0), Some(3));
        assert_eq!(latest_at_or_before(&r, 2.5), Some(3));
        assert_eq!(latest_at_or_before(&r, 1.5), Some(0));
    }

    #[test]
    fn unsorted_or_nan_stamps_do_not_panic() {
        let s = [3.0, f64::NAN, 1.0, 2.0];
        for t in [0.0, 1.5, 2.5, 10.0] {
            let _ = nearest(&s, t);
            let _ = latest_at_or_before(&s, t);
        }
    }
}
