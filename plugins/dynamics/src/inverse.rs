//! The inverse dynamics of a whole trial: a posture series in, per frame the joint torques, the
//! ground reaction force and centre of pressure of each foot, the residual wrench and the ZMP;
//! per trial the peaks, RMS values and OpenSim's residual guidelines.
//!
//! The ground is, unless given, found from the sole corners ([`crate::ground`]): its height (the
//! floor of the recording even when the calibrated ankle height leaves the soles a little above
//! or below y = 0) and, on a treadmill, the belt's velocity, relative to which contacts are
//! judged.
//!
//! OpenSim's guidelines (the anchor users know), evaluated per trial with the contact forces
//! found here as the "external force":
//! - peak residual force ≤ 5 % of the peak external force;
//! - peak residual moment ≤ 1 % of (centre-of-mass height × peak external force), the height the
//!   trial's mean above the ground;
//! - RRA's checklist: residual force peak < 10 N good, ≤ 25 N acceptable; RMS < 5 N good, ≤ 15 N
//!   acceptable; residual moment peak ≤ 75 N·m acceptable.
//!
//! A frame is outside the bands when its residual force or moment exceeds the first two limits.

use std::fmt::Write as _;
use std::time::Instant;

use bip_model::Model;
use nalgebra::Vector3;

use crate::contact::{ContactConfig, ContactError, ContactSolver, FrameDynamics};
use crate::ground::Ground;
use crate::rnea::{GRAVITY, NV};
use crate::series::{DEFAULT_CUTOFF_HZ, Motion, PostureSeries, SeriesError};

/// Settings of a trial's inverse dynamics.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InverseConfig {
    /// Low-pass cutoff of the postures [Hz]; 0 for plain central differences.
    pub cutoff_hz: f64,
    /// Friction coefficient.
    pub mu: f64,
    /// The ground; `None` to find it from the sole corners (module doc).
    pub ground: Option<Ground>,
}

impl Default for InverseConfig {
    fn default() -> Self {
        Self {
            cutoff_hz: DEFAULT_CUTOFF_HZ,
            mu: ContactConfig::default().mu,
            ground: None,
        }
    }
}

/// What stops a trial's inverse dynamics.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InverseError {
    #[error(transparent)]
    Series(#[from] SeriesError),
    #[error(transparent)]
    Contact(#[from] ContactError),
}

/// Peak and RMS of the residual.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct ResidualStats {
    pub force_peak_n: f64,
    pub force_rms_n: f64,
    pub moment_peak_nm: f64,
    pub moment_rms_nm: f64,
    /// The same in % of body weight (moments: of body weight × 1 m).
    pub force_peak_pct_bw: f64,
    pub force_rms_pct_bw: f64,
    pub moment_peak_pct_bw_m: f64,
    pub moment_rms_pct_bw_m: f64,
}

/// A rating on RRA's checklist.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Rating {
    Good,
    Acceptable,
    Bad,
}

impl Rating {
    fn of(value: f64, good: f64, acceptable: f64) -> Self {
        if value < good {
            Rating::Good
        } else if value <= acceptable {
            Rating::Acceptable
        } else {
            Rating::Bad
        }
    }
}

/// OpenSim's residual guidelines for one trial (module doc).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Guidelines {
    pub peak_external_force_n: f64,
    pub com_height_m: f64,
    /// 5 % of the peak external force [N].
    pub force_band_n: f64,
    /// 1 % of COM height × peak external force [N·m].
    pub moment_band_nm: f64,
    pub force_within_band: bool,
    pub moment_within_band: bool,
    pub rra_force_peak: Rating,
    pub rra_force_rms: Rating,
    pub rra_moment_peak: Rating,
}

/// Frames whose residual exceeds the guideline bands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct OutsideBands {
    pub force: usize,
    pub moment: usize,
}

/// Median and 99th percentile of a per-frame time [µs].
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Timing {
    pub median: f64,
    pub p99: f64,
}

/// A trial's summary (what `dynamics inverse --json` prints).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct InverseStats {
    pub frames: usize,
    pub cutoff_hz: f64,
    pub mu: f64,
    pub ground_y_m: f64,
    /// Velocity of the ground's surface [m/s], world X and Z (a treadmill; zero overground).
    pub ground_velocity_m_s: [f64; 2],
    pub held_rows: usize,
    /// Peak |τ| per joint, `q1`..`q15` [N·m].
    pub torque_peak_nm: std::collections::BTreeMap<String, f64>,
    pub residual: ResidualStats,
    pub guidelines: Guidelines,
    pub frames_outside_bands: OutsideBands,
    /// Inverse dynamics and contact problem per frame (derivatives excluded).
    pub time_per_frame_us: Timing,
}

/// The inverse dynamics of every frame of a trial.
#[derive(Clone, Debug, PartialEq)]
pub struct InverseTrial {
    pub time: Vec<f64>,
    pub frames: Vec<FrameDynamics>,
    pub stats: InverseStats,
}

/// Runs the inverse dynamics of `series`; `progress(done)` is called every few hundred frames.
pub fn run(
    model: &Model,
    series: &PostureSeries,
    cfg: &InverseConfig,
    mut progress: impl FnMut(usize),
) -> Result<InverseTrial, InverseError> {
    let motion = series.motion(cfg.cutoff_hz)?;
    let ground = match cfg.ground {
        Some(g) => g,
        None => Ground::estimate(model, &motion)?,
    };
    let mut solver = ContactSolver::new(
        model,
        ContactConfig {
            mu: cfg.mu,
            ground_y: ground.height_m,
            ground_velocity: ground.velocity_m_s,
            ..ContactConfig::default()
        },
    )?;
    let n = motion.time.len();
    let mut frames = vec![FrameDynamics::default(); n];
    let mut micros = Vec::with_capacity(n);
    for (k, out) in frames.iter_mut().enumerate() {
        let start = Instant::now();
        solver.solve(model, &motion.q[k], &motion.qd[k], &motion.qdd[k], out);
        micros.push(start.elapsed().as_secs_f64() * 1e6);
        if k % 256 == 0 {
            progress(k);
        }
    }
    progress(n);
    let stats = statistics(model, &motion, &frames, cfg, &ground, micros);
    Ok(InverseTrial {
        time: motion.time,
        frames,
        stats,
    })
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    match sorted.len() {
        0 => 0.0,
        n => sorted[(((n - 1) as f64) * p).round() as usize],
    }
}

fn statistics(
    model: &Model,
    motion: &Motion,
    frames: &[FrameDynamics],
    cfg: &InverseConfig,
    ground: &Ground,
    mut micros: Vec<f64>,
) -> InverseStats {
    let n = frames.len().max(1) as f64;
    let bw = model.total_mass() * GRAVITY.norm();
    let peak = |f: &dyn Fn(&FrameDynamics) -> f64| frames.iter().map(f).fold(0.0, f64::max);
    let rms = |f: &dyn Fn(&FrameDynamics) -> f64| {
        (frames.iter().map(|x| f(x).powi(2)).sum::<f64>() / n).sqrt()
    };
    let force = |x: &FrameDynamics| x.residual_force.norm();
    let moment = |x: &FrameDynamics| x.residual_moment.norm();
    let residual = ResidualStats {
        force_peak_n: peak(&force),
        force_rms_n: rms(&force),
        moment_peak_nm: peak(&moment),
        moment_rms_nm: rms(&moment),
        force_peak_pct_bw: 100.0 * peak(&force) / bw,
        force_rms_pct_bw: 100.0 * rms(&force) / bw,
        moment_peak_pct_bw_m: 100.0 * peak(&moment) / bw,
        moment_rms_pct_bw_m: 100.0 * rms(&moment) / bw,
    };
    let external = peak(&|x: &FrameDynamics| (x.feet[0].force + x.feet[1].force).norm());
    let mut data = model.new_data();
    let com_height = motion
        .q
        .iter()
        .map(|q| {
            model.forward_kinematics(&mut data, q);
            model.center_of_mass(&data).y - ground.height_m
        })
        .sum::<f64>()
        / n;
    let force_band = 0.05 * external;
    let moment_band = 0.01 * com_height * external;
    let guidelines = Guidelines {
        peak_external_force_n: external,
        com_height_m: com_height,
        force_band_n: force_band,
        moment_band_nm: moment_band,
        force_within_band: residual.force_peak_n <= force_band,
        moment_within_band: residual.moment_peak_nm <= moment_band,
        rra_force_peak: Rating::of(residual.force_peak_n, 10.0, 25.0),
        rra_force_rms: Rating::of(residual.force_rms_n, 5.0, 15.0),
        rra_moment_peak: Rating::of(residual.moment_peak_nm, 75.0, 75.0),
    };
    let frames_outside_bands = OutsideBands {
        force: frames.iter().filter(|x| force(x) > force_band).count(),
        moment: frames.iter().filter(|x| moment(x) > moment_band).count(),
    };
    micros.sort_by(f64::total_cmp);
    InverseStats {
        frames: frames.len(),
        cutoff_hz: cfg.cutoff_hz,
        mu: cfg.mu,
        ground_y_m: ground.height_m,
        ground_velocity_m_s: ground.velocity_m_s,
        held_rows: motion.held_rows,
        torque_peak_nm: (0..15)
            .map(|i| {
                (
                    format!("q{}", i + 1),
                    peak(&|x: &FrameDynamics| x.tau[i].abs()),
                )
            })
            .collect(),
        residual,
        guidelines,
        frames_outside_bands,
        time_per_frame_us: Timing {
            median: percentile(&micros, 0.5),
            p99: percentile(&micros, 0.99),
        },
    }
}

/// The CSV header of the torque, contact and residual columns (after `time`): `tau1..tau21`,
/// `grf_r_x..cop_r_z`, `grf_l_x..cop_l_z`, `res_fx..res_mz`, `zmp_x`, `zmp_z`.
pub fn csv_columns() -> String {
    let mut s = String::new();
    for i in 1..=NV {
        let _ = write!(s, "tau{i},");
    }
    for side in ["r", "l"] {
        for what in ["grf", "cop"] {
            for c in ["x", "y", "z"] {
                let _ = write!(s, "{what}_{side}_{c},");
            }
        }
    }
    s.push_str("res_fx,res_fy,res_fz,res_mx,res_my,res_mz,zmp_x,zmp_z");
    s
}

/// Appends the fields of [`csv_columns`] for one frame (a leading comma, no newline); an
/// undefined centre of pressure or ZMP is written as empty fields.
pub fn write_csv_fields(s: &mut String, f: &FrameDynamics) {
    let v3 = |s: &mut String, v: &Vector3<f64>| {
        let _ = write!(s, ",{},{},{}", v.x, v.y, v.z);
    };
    for t in &f.tau {
        let _ = write!(s, ",{t}");
    }
    for foot in &f.feet {
        v3(s, &foot.force);
        match &foot.cop {
            Some(c) => v3(s, c),
            None => s.push_str(",,,"),
        }
    }
    v3(s, &f.residual_force);
    v3(s, &f.residual_moment);
    match f.zmp {
        Some([x, z]) => {
            let _ = write!(s, ",{x},{z}");
        }
        None => s.push_str(",,"),
    }
}

impl InverseTrial {
    /// The whole trial as CSV: `time` then [`csv_columns`], SI units, model axes.
    pub fn csv(&self) -> String {
        let mut s = format!("time,{}\n", csv_columns());
        for (t, f) in self.time.iter().zip(&self.frames) {
            let _ = write!(s, "{t}");
            write_csv_fields(&mut s, f);
            s.push('\n');
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_model::standing;

    /// Standing on both flat feet, the trunk swaying: dynamically consistent, so the contacts
    /// explain everything.
    fn sway(rate_hz: f64, seconds: f64) -> PostureSeries {
        let n = (rate_hz * seconds) as usize;
        let mut s = PostureSeries::default();
        for k in 0..n {
            let t = k as f64 / rate_hz;
            let mut q = standing();
            let w = 2.0 * std::f64::consts::PI * t;
            q[12] = 0.1 * w.sin();
            q[13] = 0.05 * (0.7 * w).sin();
            q[14] = -0.1 + 0.08 * w.cos();
            s.time.push(t);
            s.q.push(q);
        }
        s
    }

    #[test]
    fn a_consistent_motion_needs_no_residual() {
        let model = Model::bip2000();
        let series = sway(200.0, 3.0);
        let trial = run(&model, &series, &InverseConfig::default(), |_| {}).unwrap();
        let st = &trial.stats;
        assert_eq!(st.frames, 600);
        assert!(st.ground_y_m.abs() < 1e-12, "{}", st.ground_y_m);
        assert!(st.residual.force_peak_n < 0.05, "{st:?}");
        assert!(st.residual.moment_peak_nm < 0.05, "{st:?}");
        assert!(st.guidelines.force_within_band && st.guidelines.moment_within_band);
        assert_eq!(st.guidelines.rra_force_peak, Rating::Good);
        assert_eq!(st.frames_outside_bands, OutsideBands::default());
        // The trunk's joints work; the ankles hold the sway.
        assert!(
            st.torque_peak_nm["q15"] > 5.0 && st.torque_peak_nm["q2"] > 1.0,
            "{st:?}"
        );
        for f in &trial.frames {
            let [x, z] = f.zmp.unwrap();
            assert!((-0.12..0.17).contains(&x) && z.abs() < 0.2, "zmp {x} {z}");
            let total = f.feet[0].force + f.feet[1].force;
            assert!((total - f.needed_force).norm() < 0.05);
        }
    }

    #[test]
    fn csv_has_the_issue_columns() {
        let model = Model::bip2000();
        let mut series = sway(100.0, 0.5);
        for q in series.q.iter_mut().skip(35) {
            q[16] = 0.2; // the last frames in the air: no centre of pressure
        }
        let trial = run(
            &model,
            &series,
            &InverseConfig {
                cutoff_hz: 0.0,
                ..Default::default()
            },
            |_| {},
        )
        .unwrap();
        let text = trial.csv();
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().unwrap().split(',').collect();
        assert_eq!(header.len(), 1 + 21 + 12 + 8);
        assert_eq!(&header[..3], ["time", "tau1", "tau2"]);
        assert_eq!(
            &header[22..28],
            [
                "grf_r_x", "grf_r_y", "grf_r_z", "cop_r_x", "cop_r_y", "cop_r_z"
            ]
        );
        assert_eq!(
            &header[34..],
            [
                "res_fx", "res_fy", "res_fz", "res_mx", "res_my", "res_mz", "zmp_x", "zmp_z"
            ]
        );
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert_eq!(rows.len(), 50);
        assert!(rows.iter().all(|r| r.len() == header.len()));
        assert!(rows[5][25].parse::<f64>().is_ok());
        assert_eq!(rows[45][25], "");
        assert!(!text.contains("NaN") && !text.contains("inf"));
    }
}
