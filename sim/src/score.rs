//! Figures against the simulator's truth, one definition for the demo, the
//! on-board tests and the benches, so they all report the same quantity.

/// Euclidean distance between two points, metres.
pub fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// The `q` quantile (0 to 1) of `v`, the nearest-rank value after sorting
/// `v` in place; NaN for no values.
pub fn percentile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v.get(i).copied().unwrap_or(f64::NAN)
}

/// The fraction (0 to 1) of `v` at or under `limit`; 0 for no values.
pub fn fraction_within(v: &[f64], limit: f64) -> f64 {
    v.iter().filter(|&&e| e <= limit).count() as f64 / v.len().max(1) as f64
}

/// [`fraction_within`] as a percentage.
pub fn percent_within(v: &[f64], limit: f64) -> f64 {
    100.0 * v.iter().filter(|&&x| x <= limit).count() as f64 / v.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_take_the_nearest_rank_and_nan_when_empty() {
        let mut v = vec![5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(percentile(&mut v, 0.5), 3.0);
        assert_eq!(percentile(&mut v, 0.95), 5.0);
        assert_eq!(percentile(&mut v, 0.0), 1.0);
        assert!(percentile(&mut [], 0.5).is_nan());
        assert_eq!(distance([0.0, 0.0, 0.0], [3.0, 4.0, 12.0]), 13.0);
        assert_eq!(fraction_within(&[0.01, 0.02, 0.03, 0.05], 0.02), 0.5);
        assert_eq!(percent_within(&[0.01, 0.02, 0.03, 0.05], 0.02), 50.0);
        assert_eq!(fraction_within(&[], 0.02), 0.0);
    }
}
