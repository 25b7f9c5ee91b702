//! Low-pass filtering and differentiation: zero-phase for recordings, causal for live streams.
//!
//! The filter is a 4th-order Butterworth low-pass (two second-order sections, bilinear transform
//! with the cutoff pre-warped) run forward and then backward, so it has no phase lag and its
//! magnitude response is the square of the Butterworth's (−6 dB at the cutoff). The ends are
//! handled as SciPy's `sosfiltfilt` does: the signal is extended at each end by its point
//! reflection (odd extension), and each pass starts from the sections' steady state for its first
//! sample, so a constant comes out unchanged; a test compares with SciPy. The extension is
//! longer than SciPy's default of 15 samples: three periods of the cutoff (at least 15, at most
//! the signal's length − 1), so that the start-up transient (time constant ≈ 1/(2.4 fc)) has died
//! out before the first real sample: at 600 Hz and 6 Hz SciPy's 15 samples are 25 ms, a third of
//! one time constant, and bend the velocities of the first 0.2 s. Derivatives are central differences (second order),
//! one-sided second-order differences at the two ends.
//!
//! Live streams cannot look ahead: [`CausalFilter`] is a 2nd-order Butterworth low-pass written as
//! a state-variable filter (`ẍ = ωc² (u − x) − √2 ωc ẋ`), stepped by the trapezoidal rule from
//! sample to sample (any spacing), so it gives the filtered signal *and* its exact first and
//! second derivatives without differencing noise twice. Its delay is the group delay at low
//! frequency, `√2 / ωc` (37.5 ms at 6 Hz).

/// Order of the Butterworth filter.
pub const ORDER: usize = 4;

/// Fewest samples of the odd extension at each end (SciPy's default for a 4th-order filter).
const MIN_PAD: usize = 15;

/// Length of the odd extension in periods of the cutoff.
const PAD_PERIODS: f64 = 3.0;

/// What is wrong with a filter request.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FilterError {
    /// The cutoff is not a positive frequency below the Nyquist frequency.
    #[error(
        "cutoff {cutoff_hz} Hz must be positive and below half the sampling rate ({rate_hz} Hz)"
    )]
    BadCutoff { cutoff_hz: f64, rate_hz: f64 },
}

/// One second-order section, direct form II transposed (`b0 b1 b2`, `a1 a2`; a0 = 1).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Section {
    b: [f64; 3],
    a: [f64; 2],
}

impl Section {
    /// Steady state (z1, z2) of the section for a constant input `x` (unit DC gain).
    fn steady_state(&self, x: f64) -> [f64; 2] {
        let z2 = (self.b[2] - self.a[1]) * x;
        [(self.b[1] - self.a[0]) * x + z2, z2]
    }
}

/// A zero-phase 4th-order Butterworth low-pass filter for one sampling rate.
#[derive(Clone, Debug, PartialEq)]
pub struct Butterworth {
    sections: [Section; ORDER / 2],
    /// Samples of the odd extension at each end (before capping to the signal).
    pad: usize,
}

impl Butterworth {
    /// The low-pass filter with cutoff `cutoff_hz` for samples at `rate_hz`.
    pub fn new(cutoff_hz: f64, rate_hz: f64) -> Result<Self, FilterError> {
        let nyquist = 0.5 * rate_hz;
        if !(cutoff_hz > 0.0 && cutoff_hz < nyquist && rate_hz.is_finite()) {
            return Err(FilterError::BadCutoff { cutoff_hz, rate_hz });
        }
        let k = (std::f64::consts::PI * cutoff_hz / rate_hz).tan();
        // Analog poles of the normalised prototype at angles π/2 + (2i+1)π/(2N): each pair gives
        // s² + 2ζ s + 1 with ζ = sin((2i+1)π/(2N)).
        let sections = std::array::from_fn(|i| {
            let two_zeta =
                2.0 * ((2 * i + 1) as f64 * std::f64::consts::PI / (2 * ORDER) as f64).sin();
            let a0 = 1.0 + two_zeta * k + k * k;
            let kk = k * k / a0;
            Section {
                b: [kk, 2.0 * kk, kk],
                a: [(2.0 * k * k - 2.0) / a0, (1.0 - two_zeta * k + k * k) / a0],
            }
        });
        let pad = ((PAD_PERIODS * rate_hz / cutoff_hz).ceil() as usize).max(MIN_PAD);
        Ok(Self { sections, pad })
    }

    /// Samples of the odd extension at each end (for signals longer than that).
    pub fn pad(&self) -> usize {
        self.pad
    }

    /// Filters `x` in place, forward and backward. `ext` is scratch space (resized, reused).
    pub fn filtfilt(&self, x: &mut [f64], ext: &mut Vec<f64>) {
        let n = x.len();
        if n < 2 {
            return;
        }
        let pad = self.pad.min(n - 1);
        ext.clear();
        ext.extend((1..=pad).rev().map(|i| 2.0 * x[0] - x[i]));
        ext.extend_from_slice(x);
        ext.extend((1..=pad).map(|i| 2.0 * x[n - 1] - x[n - 1 - i]));
        self.pass(ext);
        ext.reverse();
        self.pass(ext);
        ext.reverse();
        x.copy_from_slice(&ext[pad..pad + n]);
    }

    /// One causal pass over `x`, from the steady state of its first sample.
    fn pass(&self, x: &mut [f64]) {
        let Some(&first) = x.first() else {
            return;
        };
        let mut z = self.sections.map(|s| s.steady_state(first));
        for v in x.iter_mut() {
            let mut u = *v;
            for (s, z) in self.sections.iter().zip(z.iter_mut()) {
                let y = s.b[0] * u + z[0];
                z[0] = s.b[1] * u - s.a[0] * y + z[1];
                z[1] = s.b[2] * u - s.a[1] * y;
                u = y;
            }
            *v = u;
        }
    }
}

/// A causal 2nd-order Butterworth low-pass of `N` signals with their derivatives (module
/// documentation). No allocation.
#[derive(Clone, Debug, PartialEq)]
pub struct CausalFilter<const N: usize> {
    /// Cutoff [rad/s].
    omega: f64,
    /// Time, input, output and its rate at the last sample.
    last: Option<(f64, [f64; N], [f64; N], [f64; N])>,
}

impl<const N: usize> CausalFilter<N> {
    /// A filter with cutoff `cutoff_hz`; the first sample passes unchanged, at rest.
    pub fn new(cutoff_hz: f64) -> Result<Self, FilterError> {
        if !(cutoff_hz > 0.0 && cutoff_hz.is_finite()) {
            return Err(FilterError::BadCutoff {
                cutoff_hz,
                rate_hz: f64::INFINITY,
            });
        }
        Ok(Self {
            omega: std::f64::consts::TAU * cutoff_hz,
            last: None,
        })
    }

    /// The delay of slow motions through the filter [s] (`√2 / ωc`).
    pub fn delay_s(&self) -> f64 {
        std::f64::consts::SQRT_2 / self.omega
    }

    /// Forgets the past: the next sample starts the filter again.
    pub fn reset(&mut self) {
        self.last = None;
    }

    /// The sample `u` at `time` [s] (after the previous one): the filtered value `x`, its rate
    /// `v` and its acceleration `a`. A time that does not increase restarts the filter.
    pub fn push(
        &mut self,
        time: f64,
        u: &[f64; N],
        x: &mut [f64; N],
        v: &mut [f64; N],
        a: &mut [f64; N],
    ) {
        let w = self.omega;
        let zeta = std::f64::consts::FRAC_1_SQRT_2;
        match &self.last {
            Some((t0, u0, x0, v0)) if time > *t0 => {
                // (I − hA/2) s⁺ = (I + hA/2) s + h B (u + u⁺)/2, A = [0 1; −ω² −2ζω], B = [0; ω²].
                let h = time - t0;
                let (hw2, hzw) = (h * w * w, h * zeta * w);
                let det = 1.0 + hzw + 0.25 * h * hw2;
                for i in 0..N {
                    let r0 = x0[i] + 0.5 * h * v0[i];
                    let r1 = -0.5 * hw2 * x0[i] + (1.0 - hzw) * v0[i] + 0.5 * hw2 * (u0[i] + u[i]);
                    x[i] = ((1.0 + hzw) * r0 + 0.5 * h * r1) / det;
                    v[i] = (r1 - 0.5 * hw2 * r0) / det;
                    a[i] = w * w * (u[i] - x[i]) - 2.0 * zeta * w * v[i];
                }
            }
            _ => {
                x.copy_from_slice(u);
                v.fill(0.0);
                a.fill(0.0);
            }
        }
        self.last = Some((time, *u, *x, *v));
    }
}

/// First and second derivatives of `x` sampled every `dt`: central differences inside,
/// second-order one-sided differences at the ends (`v`, `a` as long as `x`). With two samples
/// the velocity is their slope and the acceleration zero; with one, both are zero.
pub fn differentiate(x: &[f64], dt: f64, v: &mut [f64], a: &mut [f64]) {
    let n = x.len();
    assert!(v.len() == n && a.len() == n, "one derivative per sample");
    match n {
        0 => return,
        1 => {
            v[0] = 0.0;
            a[0] = 0.0;
            return;
        }
        2 => {
            let s = (x[1] - x[0]) / dt;
            v.fill(s);
            a.fill(0.0);
            return;
        }
        _ => {}
    }
    for i in 1..n - 1 {
        v[i] = (x[i + 1] - x[i - 1]) / (2.0 * dt);
        a[i] = (x[i + 1] - 2.0 * x[i] + x[i - 1]) / (dt * dt);
    }
    v[0] = (-3.0 * x[0] + 4.0 * x[1] - x[2]) / (2.0 * dt);
    v[n - 1] = (3.0 * x[n - 1] - 4.0 * x[n - 2] + x[n - 3]) / (2.0 * dt);
    if n >= 4 {
        a[0] = (2.0 * x[0] - 5.0 * x[1] + 4.0 * x[2] - x[3]) / (dt * dt);
        a[n - 1] = (2.0 * x[n - 1] - 5.0 * x[n - 2] + 4.0 * x[n - 3] - x[n - 4]) / (dt * dt);
    } else {
        a[0] = a[1];
        a[n - 1] = a[1];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_pass_unchanged_and_ramps_inside() {
        let f = Butterworth::new(6.0, 100.0).unwrap();
        let mut ext = Vec::new();
        for n in [2, 5, 16, 200] {
            let mut y = vec![-1.5; n];
            f.filtfilt(&mut y, &mut ext);
            assert!(y.iter().all(|v| (v + 1.5).abs() < 1e-12), "n = {n}: {y:?}");
        }
        // A ramp away from the ends (the start-up transients have died out).
        let ramp: Vec<f64> = (0..2000).map(|i| 3.0 - 0.5 * i as f64).collect();
        let mut y = ramp.clone();
        f.filtfilt(&mut y, &mut ext);
        for i in 500..1500 {
            assert!(
                (y[i] - ramp[i]).abs() < 1e-9,
                "{i}: {} vs {}",
                y[i],
                ramp[i]
            );
        }
    }

    #[test]
    fn attenuates_above_the_cutoff() {
        let (fs, fc) = (200.0, 6.0);
        let f = Butterworth::new(fc, fs).unwrap();
        let mut ext = Vec::new();
        let mut amplitude = |hz: f64| {
            let mut y: Vec<f64> = (0..2000)
                .map(|i| (2.0 * std::f64::consts::PI * hz * i as f64 / fs).sin())
                .collect();
            f.filtfilt(&mut y, &mut ext);
            y[500..1500].iter().fold(0.0f64, |m, v| m.max(v.abs()))
        };
        assert!((amplitude(1.0) - 1.0).abs() < 1e-3);
        assert!((amplitude(fc) - 0.5).abs() < 0.01); // |H|² at the cutoff
        assert!(amplitude(30.0) < 1e-5);
    }

    #[test]
    fn refuses_cutoffs_beyond_nyquist() {
        assert!(Butterworth::new(50.0, 100.0).is_err());
        assert!(Butterworth::new(0.0, 100.0).is_err());
        assert!(Butterworth::new(f64::NAN, 100.0).is_err());
    }

    #[test]
    fn causal_filter_follows_slow_motion_with_its_delay_and_stops_noise() {
        let (fs, fc) = (200.0, 6.0);
        let mut f = CausalFilter::<2>::new(fc).unwrap();
        let delay = f.delay_s();
        assert!((delay - 0.0375).abs() < 1e-4);
        let (mut x, mut v, mut a) = ([0.0; 2], [0.0; 2], [0.0; 2]);
        let hz = 0.5; // a slow motion, and noise at 50 Hz on the second signal
        let (mut err, mut err_v, mut noise) = (0.0f64, 0.0f64, 0.0f64);
        for k in 0..4000 {
            let t = k as f64 / fs;
            let wt = std::f64::consts::TAU * hz;
            let u = [
                (wt * t).sin(),
                0.01 * (std::f64::consts::TAU * 50.0 * t).sin(),
            ];
            f.push(t, &u, &mut x, &mut v, &mut a);
            if t > 2.0 {
                err = err.max((x[0] - (wt * (t - delay)).sin()).abs());
                err_v = err_v.max((v[0] - wt * (wt * (t - delay)).cos()).abs());
                noise = noise.max(x[1].abs());
            }
        }
        assert!(err < 2e-3 && err_v < 2e-2, "{err} {err_v}");
        assert!(noise < 0.01 * 0.02, "{noise}"); // 50 Hz: −40 dB/decade above 6 Hz
        // Its rate and acceleration are those of its output.
        let mut g = CausalFilter::<1>::new(fc).unwrap();
        let (mut x, mut v, mut a) = ([0.0], [0.0], [0.0]);
        let mut prev = (0.0, 0.0);
        for k in 0..400 {
            let t = k as f64 / fs;
            g.push(
                t,
                &[if t > 0.5 { 1.0 } else { 0.0 }],
                &mut x,
                &mut v,
                &mut a,
            );
            if k > 0 {
                assert!((x[0] - prev.0 - 0.5 * (v[0] + prev.1) / fs).abs() < 1e-12);
            }
            prev = (x[0], v[0]);
        }
        assert!((x[0] - 1.0).abs() < 1e-3 && v[0].abs() < 1e-2);
        assert!(CausalFilter::<1>::new(0.0).is_err());
    }

    #[test]
    fn differences_are_exact_on_quadratics() {
        let dt = 0.01;
        let x: Vec<f64> = (0..7)
            .map(|i| 1.0 + 2.0 * (i as f64 * dt) - 3.0 * (i as f64 * dt).powi(2))
            .collect();
        let (mut v, mut a) = (vec![0.0; 7], vec![0.0; 7]);
        differentiate(&x, dt, &mut v, &mut a);
        for i in 0..7 {
            let t = i as f64 * dt;
            assert!((v[i] - (2.0 - 6.0 * t)).abs() < 1e-9, "v[{i}]");
            assert!((a[i] + 6.0).abs() < 1e-6, "a[{i}] = {}", a[i]);
        }
    }
}
