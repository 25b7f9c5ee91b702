//! Periodic curves of one gait cycle as truncated Fourier series.
//!
//! A curve is fitted to keypoints (phase in % of the cycle, value) or to uniform samples of a
//! cycle: the keypoints are joined by periodic linear interpolation, sampled, transformed by a
//! discrete Fourier transform and cut after a few harmonics, which leaves a smooth (infinitely
//! differentiable) periodic function close to the keypoints.

use std::f64::consts::TAU;

/// Samples per cycle used when fitting keypoints.
const FIT_SAMPLES: usize = 256;

/// `value(phase) = a0 + Σ_h a_h cos(2π h phase) + b_h sin(2π h phase)`, phase in cycles.
#[derive(Clone, Debug, PartialEq)]
pub struct Fourier {
    mean: f64,
    /// `[a_h, b_h]` for h = 1, 2, …
    harmonics: Vec<[f64; 2]>,
}

impl Fourier {
    /// Fits `n_harmonics` harmonics to periodic keypoints `(percent of cycle, value)`, sorted by
    /// phase within [0, 100]; `scale` multiplies every value (unit conversion and sign).
    pub fn fit_keypoints(keys: &[(f64, f64)], scale: f64, n_harmonics: usize) -> Fourier {
        let samples: Vec<f64> = (0..FIT_SAMPLES)
            .map(|k| scale * interpolate_periodic(keys, 100.0 * k as f64 / FIT_SAMPLES as f64))
            .collect();
        Fourier::fit_samples(&samples, n_harmonics)
    }

    /// Fits `n_harmonics` harmonics to `samples` taken at phases k / n over one cycle.
    pub fn fit_samples(samples: &[f64], n_harmonics: usize) -> Fourier {
        let n = samples.len().max(1) as f64;
        let mean = samples.iter().sum::<f64>() / n;
        let harmonics = (1..=n_harmonics)
            .map(|h| {
                let (mut a, mut b) = (0.0, 0.0);
                for (k, v) in samples.iter().enumerate() {
                    let angle = TAU * h as f64 * k as f64 / n;
                    a += v * angle.cos();
                    b += v * angle.sin();
                }
                [2.0 * a / n, 2.0 * b / n]
            })
            .collect();
        Fourier { mean, harmonics }
    }

    /// Value at `phase` (in cycles; any real number, the curve has period 1).
    pub fn eval(&self, phase: f64) -> f64 {
        let mut value = self.mean;
        for (i, [a, b]) in self.harmonics.iter().enumerate() {
            let angle = TAU * (i + 1) as f64 * phase;
            value += a * angle.cos() + b * angle.sin();
        }
        value
    }
}

/// Periodic linear interpolation of keypoints `(percent, value)` at `percent` in [0, 100).
fn interpolate_periodic(keys: &[(f64, f64)], percent: f64) -> f64 {
    let Some(&(first_p, first_v)) = keys.first() else {
        return 0.0;
    };
    let &(last_p, last_v) = keys.last().unwrap_or(&(first_p, first_v));
    // Wrap-around segment between the last key and the first key of the next cycle.
    let wrap = |p: f64| {
        let span = first_p + 100.0 - last_p;
        if span <= 0.0 {
            return first_v;
        }
        let t = (p - last_p).rem_euclid(100.0) / span;
        last_v + t * (first_v - last_v)
    };
    if percent < first_p || percent >= last_p {
        return wrap(percent);
    }
    for pair in keys.windows(2) {
        let ((p0, v0), (p1, v1)) = (pair[0], pair[1]);
        if percent >= p0 && percent < p1 {
            return v0 + (percent - p0) / (p1 - p0) * (v1 - v0);
        }
    }
    last_v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recovers_a_pure_harmonic_exactly() {
        let samples: Vec<f64> = (0..64)
            .map(|k| 0.3 + 2.0 * (TAU * 2.0 * k as f64 / 64.0 + 0.4).sin())
            .collect();
        let f = Fourier::fit_samples(&samples, 4);
        for k in 0..50 {
            let p = k as f64 / 37.0;
            let expected = 0.3 + 2.0 * (TAU * 2.0 * p + 0.4).sin();
            assert!((f.eval(p) - expected).abs() < 1e-12);
        }
    }

    #[test]
    fn keypoint_fit_is_periodic_and_close_to_smooth_keys() {
        // A triangle wave: the fit stays close to it away from the corners.
        let keys = [
            (0.0, 0.0),
            (25.0, 1.0),
            (50.0, 0.0),
            (75.0, -1.0),
            (100.0, 0.0),
        ];
        let f = Fourier::fit_keypoints(&keys, 2.0, 9);
        assert!((f.eval(0.1) - f.eval(1.1)).abs() < 1e-12);
        assert!((f.eval(0.125) - 1.0).abs() < 0.05, "{}", f.eval(0.125));
        assert!((f.eval(0.625) + 1.0).abs() < 0.05);
    }

    #[test]
    fn interpolation_wraps_between_last_and_first_key() {
        let keys = [(10.0, 1.0), (60.0, 3.0)];
        assert!((interpolate_periodic(&keys, 35.0) - 2.0).abs() < 1e-12);
        // From 60 % (3.0) to 110 % (1.0): 85 % is halfway.
        assert!((interpolate_periodic(&keys, 85.0) - 2.0).abs() < 1e-12);
        assert!((interpolate_periodic(&keys, 5.0) - 1.2).abs() < 1e-12);
    }
}
