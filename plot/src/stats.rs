//! The statistics the charts and results tables show: binomial intervals and means over seeds.

/// Student's t two-sided 95% quantiles for 1–30 degrees of freedom (standard tables).
const T975: [f64; 30] = [
    12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
    2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
    2.052, 2.048, 2.045, 2.042,
];

/// Wilson score interval for `k` successes in `n` trials at 95% (z = 1.96); `(0, 1)` for n = 0.
pub fn wilson(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / d;
    let half = z / d * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Mean and standard error of the mean (sample standard deviation / √n); the error is `None`
/// below two values. `None` for no values.
pub fn mean_se(values: &[f64]) -> Option<(f64, Option<f64>)> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    let se = (n >= 2).then(|| {
        let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
        (var / n as f64).sqrt()
    });
    Some((mean, se))
}

/// The two-sided 95% quantile of Student's t with `df` degrees of freedom (the half-width of a
/// 95% t-interval is this times the standard error). Beyond 30 it takes the next tabulated
/// value below `df` (40, 60, 120, then the normal 1.96), so the interval is never too narrow.
/// `df = 0` (one value) has no interval: infinity.
pub fn t975(df: usize) -> f64 {
    match df {
        0 => f64::INFINITY,
        1..=30 => T975[df - 1],
        31..=39 => 2.042,
        40..=59 => 2.021,
        60..=119 => 2.000,
        120..=999 => 1.980,
        _ => 1.960,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// P(|T| ≤ q) for Student's t with `df` degrees of freedom, by quadrature: with
    /// x = √df·tan θ the density (1 + x²/df)^(−(df+1)/2) dx becomes cos^(df−1) θ dθ up to a
    /// constant, so the probability is a ratio of two integrals of cos^(df−1) over bounded
    /// ranges, and neither the gamma function nor a table enters.
    fn t_mass_within(q: f64, df: usize) -> f64 {
        let integral = |hi: f64| {
            let n = 20_000;
            let h = 2.0 * hi / n as f64;
            let f = |th: f64| th.cos().powi(df as i32 - 1);
            // Simpson's rule on [-hi, hi].
            let mut s = f(-hi) + f(hi);
            for i in 1..n {
                s += f(-hi + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
            }
            s * h / 3.0
        };
        integral((q / (df as f64).sqrt()).atan()) / integral(std::f64::consts::FRAC_PI_2)
    }

    #[test]
    fn t_quantiles_hold_95_percent_of_the_mass() {
        for df in (1..=30).chain([40, 60, 120]) {
            let mass = t_mass_within(t975(df), df);
            assert!((mass - 0.95).abs() < 2e-4, "df {df}: {mass}");
        }
        // Between table rows the next row below is used: wider, never narrower.
        for df in [31, 45, 100, 500] {
            assert!(t_mass_within(t975(df), df) >= 0.95 - 2e-4, "df {df}");
        }
        assert_eq!(t975(10_000), 1.960);
        assert!(t975(0).is_infinite());
    }

    #[test]
    fn mean_and_standard_error_match_a_hand_computation() {
        // values 1, 2, 3, 6: mean 3, sample variance (4 + 1 + 0 + 9) / 3 = 14/3.
        let (m, se) = mean_se(&[1.0, 2.0, 3.0, 6.0]).unwrap();
        assert!((m - 3.0).abs() < 1e-12);
        assert!((se.unwrap() - (14.0f64 / 3.0 / 4.0).sqrt()).abs() < 1e-12);
        assert_eq!(mean_se(&[0.4]), Some((0.4, None)));
        assert_eq!(mean_se(&[]), None);
    }
}
