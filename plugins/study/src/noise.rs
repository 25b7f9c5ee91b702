//! Error against Gaussian marker noise (report §3.3.4, Fig. 3.8): static reconstructions with
//! free dimensions (the report's set-up) and tracking with calibrated dimensions.

use super::metrics::{QError, mean};
use super::output::{Chart, Series, Style, Table, f};
use super::reconstruct::{calibration_frames, solve_cold, static_solver, tracking_solver};
use super::{StudyError, StudyOptions, progress_bar};
use bip_capture::synthetic::SubjectConfig;
use bip_model::Model;
use serde::Serialize;

/// Noise levels (standard deviation per coordinate), m; 12.5 mm is the report's example.
pub const LEVELS_M: [f64; 9] = [0.0, 0.0005, 0.001, 0.002, 0.005, 0.0075, 0.01, 0.0125, 0.02];

#[derive(Clone, Debug, Serialize)]
pub struct NoiseRow {
    pub noise_std_m: f64,
    /// Static, free dimensions: mean over frames.
    pub static_error: QError,
    /// Tracking, calibrated dimensions: mean over frames after the calibration window.
    pub tracking_error: QError,
    /// The dimensions the tracking solver calibrated: Σ|Δ| over the 4, mm.
    pub calibrated_dims_mm: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct NoiseSummary {
    pub frames: usize,
    pub rows: Vec<NoiseRow>,
}

pub fn run(options: &StudyOptions) -> Result<NoiseSummary, StudyError> {
    if options.frames == 0 {
        return Err(StudyError::TooSmall {
            what: "frames",
            value: 0,
            min: 1,
        });
    }
    let model = Model::bip2000();
    let bar = progress_bar(options, LEVELS_M.len() as u64, "noise");
    let window = calibration_frames();
    let mut rows = Vec::with_capacity(LEVELS_M.len());
    for noise in LEVELS_M {
        let config = SubjectConfig {
            noise_std_m: noise,
            ..SubjectConfig::default()
        };
        let mut sub = super::postures::subject(&model, options, config)?;
        let dims = sub.config().dims;
        let mut fixed = static_solver(&model, bip_posture::SolverConfig::default().max_iterations);
        let mut tracker = tracking_solver(&model);
        let (mut static_errors, mut tracking_errors) = (Vec::new(), Vec::new());
        for i in 0..window + options.frames as u64 {
            let frame = sub.frame(i);
            let truth = sub.truth(i);
            let tracked = tracker.solve(&frame);
            if i >= window {
                tracking_errors.push(QError::of(&tracked.q, &truth));
                static_errors.push(QError::of(&solve_cold(&mut fixed, &frame).q, &truth));
            }
        }
        let calibrated = tracker.dims();
        rows.push(NoiseRow {
            noise_std_m: noise,
            static_error: mean(&static_errors),
            tracking_error: mean(&tracking_errors),
            calibrated_dims_mm: 1e3
                * calibrated
                    .iter()
                    .zip(dims)
                    .map(|(a, b)| (a - b).abs())
                    .sum::<f64>(),
        });
        bar.inc(1);
    }
    bar.finish_and_clear();
    let summary = NoiseSummary {
        frames: options.frames,
        rows,
    };
    if let Some(dir) = &options.out_dir {
        write(&summary, options, dir)?;
    }
    Ok(summary)
}

fn write(
    s: &NoiseSummary,
    options: &StudyOptions,
    dir: &std::path::Path,
) -> Result<(), StudyError> {
    let mut table = Table::new(&[
        "noise_std_mm",
        "static_angle_rms_deg",
        "static_dims_sum_mm",
        "static_pelvis_mm",
        "static_report_l1",
        "tracking_angle_rms_deg",
        "tracking_pelvis_mm",
        "calibrated_dims_sum_mm",
    ]);
    for r in &s.rows {
        table.push(vec![
            f(1e3 * r.noise_std_m, 1),
            f(r.static_error.angle_rms_deg, 3),
            f(r.static_error.dims_sum_mm, 2),
            f(r.static_error.pelvis_mm, 2),
            f(r.static_error.report_l1, 4),
            f(r.tracking_error.angle_rms_deg, 3),
            f(r.tracking_error.pelvis_mm, 2),
            f(r.calibrated_dims_mm, 2),
        ]);
    }
    let intro = format!(
        "Gaussian noise of the given standard deviation on every coordinate of the 13 markers; \
         {} frames of the {} Hz walk per level (after the solver's calibration window). Static: \
         each frame from standing, dimensions free (the report). Tracking: warm start, dimensions \
         calibrated once. Errors are means over the frames; dims_sum is Σ|Δ| over the 4 body \
         dimensions (the report's \"erreur cumulée\").",
        s.frames, options.rate_hz
    );
    table.write(dir, "noise", "Noise (report Fig. 3.8)", &intro)?;
    let line = |label: &str, g: fn(&NoiseRow) -> f64| Series {
        label: label.into(),
        points: s.rows.iter().map(|r| (1e3 * r.noise_std_m, g(r))).collect(),
        style: Style::Line,
    };
    Chart {
        title: "Error against marker noise (Fig. 3.8)".into(),
        x_label: "noise standard deviation (mm)".into(),
        y_label: "mean error".into(),
        log_y: false,
        series: vec![
            line("static: angle RMS (deg)", |r| r.static_error.angle_rms_deg),
            line("static: Σ|Δdims| (cm)", |r| {
                r.static_error.dims_sum_mm / 10.0
            }),
            line("tracking: angle RMS (deg)", |r| {
                r.tracking_error.angle_rms_deg
            }),
            line("calibrated Σ|Δdims| (cm)", |r| {
                r.calibrated_dims_mm / 10.0
            }),
        ],
    }
    .write(&dir.join("noise.png"))
}
