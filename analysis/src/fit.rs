//! Linear least squares, y = a x + b, with the textbook standard deviations.

/// Linear fit y = a x + b with standard deviations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearFit {
    /// Slope.
    pub a: f64,
    /// Intercept.
    pub b: f64,
    /// Standard deviation of a.
    pub a_std: f64,
    /// Standard deviation of b.
    pub b_std: f64,
}

/// Ordinary least squares with the textbook standard errors (needs ≥ 3 points for the
/// deviations; with 2 they are NaN).
pub fn linear_fit(points: &[(f64, f64)]) -> Option<LinearFit> {
    let n = points.len() as f64;
    if points.len() < 2 {
        return None;
    }
    let mx = points.iter().map(|p| p.0).sum::<f64>() / n;
    let my = points.iter().map(|p| p.1).sum::<f64>() / n;
    let sxx: f64 = points.iter().map(|p| (p.0 - mx).powi(2)).sum();
    if sxx == 0.0 {
        return None;
    }
    let sxy: f64 = points.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let a = sxy / sxx;
    let b = my - a * mx;
    let (a_std, b_std) = if points.len() > 2 {
        let s2 = points.iter().map(|p| (p.1 - a * p.0 - b).powi(2)).sum::<f64>() / (n - 2.0);
        ((s2 / sxx).sqrt(), (s2 * (1.0 / n + mx * mx / sxx)).sqrt())
    } else {
        (f64::NAN, f64::NAN)
    };
    Some(LinearFit { a, b, a_std, b_std })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The textbook ordinary-least-squares standard errors, written independently of
    /// `linear_fit` in the raw-sum form: with D = nΣx² − (Σx)² and s² = SSR/(n − 2),
    /// σ_a² = n s²/D and σ_b² = s² Σx²/D.
    fn textbook(points: &[(f64, f64)]) -> (f64, f64, f64, f64) {
        let n = points.len() as f64;
        let (sx, sy) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p.0, b + p.1));
        let sxx: f64 = points.iter().map(|p| p.0 * p.0).sum();
        let sxy: f64 = points.iter().map(|p| p.0 * p.1).sum();
        let d = n * sxx - sx * sx;
        let a = (n * sxy - sx * sy) / d;
        let b = (sy * sxx - sx * sxy) / d;
        let ssr: f64 = points.iter().map(|p| (p.1 - a * p.0 - b).powi(2)).sum();
        let s2 = ssr / (n - 2.0);
        (a, b, (n * s2 / d).sqrt(), (s2 * sxx / d).sqrt())
    }

    fn close(x: f64, y: f64, rel: f64) -> bool {
        (x - y).abs() <= rel * y.abs()
    }

    #[test]
    fn linear_fit_recovers_a_line_and_its_uncertainty() {
        let pts: Vec<(f64, f64)> = (0..6).map(|k| (k as f64, 4.6 - 0.118 * k as f64)).collect();
        let f = linear_fit(&pts).unwrap();
        assert!((f.a + 0.118).abs() < 1e-12 && (f.b - 4.6).abs() < 1e-12);
        assert!(f.a_std < 1e-12 && f.b_std < 1e-12);
        // Residuals ±0.1 alternating on x = 0..5. By hand: Sxx = 17.5, Σ(x − x̄)e = −0.3,
        // SSR = 0.06 − 0.3²/17.5, s² = SSR/(6 − 2); σ_a = sqrt(s²/Sxx) = 0.027994,
        // σ_b = sqrt(s² (1/6 + 2.5²/17.5)) = 0.084757. Dividing by n or n − 1 instead of
        // n − 2 changes σ by 18 % or 11 %.
        let noisy: Vec<(f64, f64)> = pts.iter().enumerate().map(|(k, p)| (p.0, p.1 + if k % 2 == 0 { 0.1 } else { -0.1 })).collect();
        let g = linear_fit(&noisy).unwrap();
        let s2: f64 = (0.06 - 0.09 / 17.5) / 4.0;
        let (sa, sb) = ((s2 / 17.5).sqrt(), (s2 * (1.0 / 6.0 + 6.25 / 17.5)).sqrt());
        assert!((sa - 0.027994).abs() < 1e-6 && (sb - 0.084757).abs() < 1e-6, "hand values {sa} {sb}");
        assert!(close(g.a, -0.118 - 0.3 / 17.5, 1e-12), "{g:?}");
        assert!(close(g.a_std, sa, 1e-4) && close(g.b_std, sb, 1e-4), "{g:?} vs σ_a = {sa}, σ_b = {sb}");
        // Unevenly spaced points, values off the axis origin: the same against the
        // raw-sum textbook form.
        let uneven: Vec<(f64, f64)> = [(-40.0, 3.71), (-31.0, 3.02), (-22.5, 2.64), (-12.0, 1.98), (-9.0, 1.41), (-2.0, 1.12), (3.5, 0.61)].to_vec();
        let h = linear_fit(&uneven).unwrap();
        let (a, b, sa, sb) = textbook(&uneven);
        assert!(close(h.a, a, 1e-10) && close(h.b, b, 1e-10), "{h:?} vs a = {a}, b = {b}");
        assert!(close(h.a_std, sa, 1e-4) && close(h.b_std, sb, 1e-4), "{h:?} vs σ_a = {sa}, σ_b = {sb}");
        // Two points fit exactly and have no uncertainty estimate.
        let two = linear_fit(&[(0.0, 1.0), (1.0, 3.0)]).unwrap();
        assert!(close(two.a, 2.0, 1e-12) && two.a_std.is_nan() && two.b_std.is_nan(), "{two:?}");
    }
}
