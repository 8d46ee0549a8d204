//! Order statistics with one definition for the whole workspace: the
//! planner's status percentiles, `aim eval`'s latency columns and bootstrap
//! intervals, and every benchmark's medians use these.
//!
//! A percentile is the nearest rank: of `n` sorted values, the one at index
//! `round((n - 1) p)`. For `p = 0.5` that is the upper median `v[n / 2]`
//! (rounding half away from zero), which is what the benchmarks report.
//! [`median`] is the textbook median (the mean of the middle two for even
//! `n`), for result tables.

/// The nearest-rank percentile `p` (clamped to 0..1) of values already
/// sorted ascending; `None` when there are none.
pub fn percentile_of_sorted<T: Copy>(sorted: &[T], p: f64) -> Option<T> {
    let last = sorted.len().checked_sub(1)?;
    let p = if p.is_nan() { 0.5 } else { p.clamp(0.0, 1.0) };
    sorted.get((last as f64 * p).round() as usize).copied()
}

/// Values sorted ascending (`NaN` last, by `f64::total_cmp`).
pub fn sorted(values: impl IntoIterator<Item = f64>) -> Vec<f64> {
    let mut v: Vec<f64> = values.into_iter().collect();
    v.sort_by(f64::total_cmp);
    v
}

/// Several nearest-rank percentiles of unsorted values with one sort; 0 for
/// each when there are none (a report's "nothing measured yet").
pub fn percentiles<const N: usize>(
    values: impl IntoIterator<Item = f64>,
    ps: [f64; N],
) -> [f64; N] {
    let s = sorted(values);
    ps.map(|p| percentile_of_sorted(&s, p).unwrap_or(0.0))
}

/// The median: the middle value, or the mean of the middle two; `NaN` when
/// there are none.
pub fn median(values: &[f64]) -> f64 {
    let s = sorted(values.iter().copied());
    let n = s.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => s[n / 2],
        _ => 0.5 * (s[n / 2 - 1] + s[n / 2]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<u64> = (0..=100).collect();
        assert_eq!(percentile_of_sorted(&v, 0.0), Some(0));
        assert_eq!(percentile_of_sorted(&v, 0.99), Some(99));
        assert_eq!(percentile_of_sorted(&v, 1.0), Some(100));
        assert_eq!(percentile_of_sorted(&v, 7.0), Some(100), "p is clamped");
        assert_eq!(percentile_of_sorted::<u64>(&[], 0.5), None);
    }

    #[test]
    fn the_fiftieth_percentile_is_the_upper_median() {
        for n in 1..40usize {
            let v: Vec<f64> = (0..n).map(|i| i as f64).collect();
            assert_eq!(percentile_of_sorted(&v, 0.5), Some(v[n / 2]), "n = {n}");
        }
    }

    #[test]
    fn percentiles_sort_once_and_default_to_zero() {
        assert_eq!(
            percentiles([3.0, 1.0, 2.0], [0.0, 0.5, 1.0]),
            [1.0, 2.0, 3.0]
        );
        assert_eq!(percentiles(Vec::<f64>::new(), [0.5, 0.99]), [0.0, 0.0]);
    }

    #[test]
    fn medians() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
        assert!(median(&[]).is_nan());
    }
}
