//! Summary statistics over seeds.
//!
//! The paper's Table III reports "Mean" and "Std." across five seeds without saying which
//! standard deviation; rl2 uses the population form (divide by n, numpy's default), so
//! that a single seed gives 0 rather than an undefined value.

/// Mean and population standard deviation of `xs`; `(NaN, NaN)` for an empty slice is
/// avoided by returning `None`.
pub fn mean_std(xs: &[f64]) -> Option<(f64, f64)> {
    if xs.is_empty() {
        return None;
    }
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
    Some((mean, var.sqrt()))
}

/// Per-index mean, minimum and maximum over several series of possibly different
/// lengths; index k uses the series that reach it.
pub fn band(series: &[Vec<f64>]) -> Vec<BandPoint> {
    let len = series.iter().map(Vec::len).max().unwrap_or(0);
    (0..len)
        .filter_map(|k| {
            let col: Vec<f64> = series
                .iter()
                .filter_map(|s| s.get(k).copied())
                .filter(|x| x.is_finite())
                .collect();
            let (mean, std) = mean_std(&col)?;
            let min = col.iter().copied().fold(f64::INFINITY, f64::min);
            let max = col.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            Some(BandPoint {
                index: k,
                mean,
                std,
                min,
                max,
            })
        })
        .collect()
}

/// One x position of a mean line with its spread over seeds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BandPoint {
    pub index: usize,
    pub mean: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
}

/// A centred moving average over `window` points (shorter at the ends), used to make
/// per-episode training curves readable as the paper's figures are.
pub fn moving_average(xs: &[f64], window: usize) -> Vec<f64> {
    if window <= 1 || xs.is_empty() {
        return xs.to_vec();
    }
    let half = window / 2;
    (0..xs.len())
        .map(|k| {
            let lo = k.saturating_sub(half);
            let hi = (k + half + 1).min(xs.len());
            xs[lo..hi].iter().sum::<f64>() / (hi - lo) as f64
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn population_std_of_known_values() {
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, population std 2 (the textbook example).
        let (m, s) = mean_std(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]).unwrap();
        assert_eq!(m, 5.0);
        assert_eq!(s, 2.0);
        assert!(mean_std(&[]).is_none());
        assert_eq!(mean_std(&[3.5]).unwrap(), (3.5, 0.0));
    }

    #[test]
    fn band_uses_series_that_reach_the_index() {
        let b = band(&[vec![1.0, 2.0, 3.0], vec![3.0, 4.0]]);
        assert_eq!(b.len(), 3);
        assert_eq!(b[0].mean, 2.0);
        assert_eq!((b[1].min, b[1].max), (2.0, 4.0));
        assert_eq!(b[2].mean, 3.0);
        assert_eq!(b[2].std, 0.0);
    }

    #[test]
    fn moving_average_keeps_length_and_constants() {
        let xs = [1.0, 1.0, 1.0, 1.0];
        assert_eq!(moving_average(&xs, 3), xs.to_vec());
        let ys = moving_average(&[0.0, 3.0, 6.0], 3);
        assert_eq!(ys, vec![1.5, 3.0, 4.5]);
    }
}
