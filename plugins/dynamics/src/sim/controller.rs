//! The tracking controller: feedforward torques from our inverse dynamics of the reference, PD on
//! the joint error, and the optional bounded assist at the pelvis.
//!
//! Feedforward: `τ_ff = RNEA(q_ref, q̇_ref, q̈_ref)[q1..q15] − Jᵀ F_c`, where `F_c` are the
//! contact forces that best explain the reference's base wrench ([`crate::contact`], computed on
//! the reference kinematics, so no loop through the simulated contacts: feeding the measured
//! forces back moved the centre of pressure to a heel and kept it there). The PD corrects the
//! rest.
//!
//! PD without torque limits is *implicit* (stable PD): rapier integrates the joint spring
//! (stiffness `kp`, rest = the reference at the end of the step) and the joint damping `kd`
//! implicitly in its multibody mass matrix, and we add `kd · q̇_ref` explicitly, so the applied
//! torque is exactly `τ_ff + kp (q_ref − q⁺) + kd (q̇_ref − q̇⁺)` on the end-of-step state (one
//! substep). This stays stable on the light ankle links even without armature. With torque
//! limits the PD is explicit on the start-of-step state, then clamped.
//!
//! Assist: the same inverse dynamics also gives the residual, the wrench at the pelvis that no
//! feasible contact force supplies; the assist applies it as a feedforward plus a PD toward the
//! reference pelvis pose, the sum bounded (like OpenSim's RRA residual actuators). With the PD
//! alone, the robot had to fall behind the reference far enough for the PD to build that wrench
//! (2 cm, saturating the 500 N bound, on the synthetic walk).

use nalgebra::{Rotation3, UnitQuaternion, Vector3};

use super::build::NJ;

/// Joint PD gains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    /// Stiffness per joint q1..q15 [N·m/rad].
    pub kp: [f64; NJ],
    /// Damping per joint [N·m·s/rad].
    pub kd: [f64; NJ],
}

/// The ankles' pitch joints (q2 right, q6 left; 0-based).
pub const ANKLE_PITCH: [usize; 2] = [1, 5];

impl Default for Gains {
    /// 10 000 N·m/rad and 200 N·m·s/rad on every joint but the ankles' pitch: BIP's geared
    /// joints are position controlled. 3000 / 60 left 1.3° RMS of joint error on the synthetic
    /// walk, these 0.4° (`docs/dynamics.md`); implicit, they stay stable at 1 ms. The ankles'
    /// pitch (q2, q6) is compliant, 1500 N·m/rad and 100 N·m·s/rad, as a landing robot's ankle
    /// control is: the flat foot settles on the floor at heel strike instead of levering the
    /// stiff leg and the pelvis up (walking5's pelvis 11.9 → 10.0 mm RMS, the walk's heel strikes
    /// from 16–27 mm to under 7 mm; the synthetic walk's joints 0.46° → 0.92° RMS).
    fn default() -> Self {
        let (mut kp, mut kd) = ([10_000.0; NJ], [200.0; NJ]);
        for i in ANKLE_PITCH {
            (kp[i], kd[i]) = (1500.0, 100.0);
        }
        Self { kp, kd }
    }
}

/// Gains and bounds of the pelvis assist.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AssistGains {
    /// Translational stiffness [N/m] and damping [N·s/m] on the pelvis centre of mass.
    pub kp: f64,
    pub kd: f64,
    /// Rotational stiffness [N·m/rad] and damping [N·m·s/rad] on the pelvis orientation.
    pub kr: f64,
    pub dr: f64,
    /// Largest force [N] and moment [N·m] the assist may apply.
    pub force_max: f64,
    pub moment_max: f64,
}

impl Default for AssistGains {
    /// 150 kN/m, 15 kN·s/m; 15 kN·m/rad, 1.5 kN·m·s/rad; at most 2000 N (about twice BIP's
    /// weight) and 1000 N·m. The walks' pelvis drops at up to 2.5 g before heel strike, which
    /// 1000 N could not pull (the pelvis 13–14 mm off; 500 N / 200 N·m before that: 25 mm), see
    /// `docs/dynamics.md`.
    fn default() -> Self {
        Self {
            kp: 150_000.0,
            kd: 15_000.0,
            kr: 15_000.0,
            dr: 1_500.0,
            force_max: 2000.0,
            moment_max: 1000.0,
        }
    }
}

/// The pelvis's centre of mass and orientation, with their velocities (world).
#[derive(Clone, Copy, Debug)]
pub(crate) struct BaseState {
    pub com: Vector3<f64>,
    pub rotation: UnitQuaternion<f64>,
    pub velocity: Vector3<f64>,
    pub angular: Vector3<f64>,
}

/// The assist wrench at the pelvis centre of mass (force, moment): the feedforward `ff` (the same
/// point and axes) plus the PD toward `target`, bounded.
pub(crate) fn assist(
    g: &AssistGains,
    now: &BaseState,
    target: &BaseState,
    ff: (Vector3<f64>, Vector3<f64>),
) -> (Vector3<f64>, Vector3<f64>) {
    let err = target.rotation * now.rotation.inverse();
    let force = ff.0 + (target.com - now.com) * g.kp + (target.velocity - now.velocity) * g.kd;
    let moment = ff.1 + err.scaled_axis() * g.kr + (target.angular - now.angular) * g.dr;
    (
        clamp_norm(force, g.force_max),
        clamp_norm(moment, g.moment_max),
    )
}

fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max { v * (max / n) } else { v }
}

/// q19..q21 (roll, yaw, pitch) of a pelvis rotation `r` given the rotation at q = 0, `r0`:
/// `r·r0ᵀ = R_Y(q20)·R_Z(q21)·R_X(q19)` (reference §1.2).
pub(crate) fn pelvis_angles(r: &Rotation3<f64>, r0: &Rotation3<f64>) -> [f64; 3] {
    let m = (r * r0.inverse()).into_inner();
    let yaw = (-m[(2, 0)]).atan2(m[(0, 0)]);
    let pitch = m[(1, 0)].clamp(-1.0, 1.0).asin();
    let roll = (-m[(1, 2)]).atan2(m[(1, 1)]);
    [roll, yaw, pitch]
}

/// The angle `a + 2πk` nearest to `near`.
pub(crate) fn unwrap_near(a: f64, near: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    a + tau * ((near - a) / tau).round()
}

#[cfg(test)]
mod tests {
    use super::*;
    use bip_model::{Model, standing};

    #[test]
    fn pelvis_angles_invert_the_model() {
        let model = Model::bip2000();
        let mut data = model.new_data();
        let q0 = standing();
        model.forward_kinematics(&mut data, &q0);
        let r0 = Rotation3::from_matrix_unchecked(*data.frame_rotation(6));
        let mut q = q0;
        q[18] = 0.3;
        q[19] = -2.5;
        q[20] = 0.4;
        model.forward_kinematics(&mut data, &q);
        let r = Rotation3::from_matrix_unchecked(*data.frame_rotation(6));
        let a = pelvis_angles(&r, &r0);
        for (k, i) in [18, 19, 20].into_iter().enumerate() {
            assert!(
                (a[k] - q[i]).abs() < 1e-12,
                "q{}: {} vs {}",
                i + 1,
                a[k],
                q[i]
            );
        }
        assert!((unwrap_near(0.1, 6.3) - (0.1 + std::f64::consts::TAU)).abs() < 1e-12);
    }

    #[test]
    fn assist_is_bounded_and_points_to_the_target() {
        let at = |x: f64| BaseState {
            com: Vector3::new(x, 1.0, 0.0),
            rotation: UnitQuaternion::identity(),
            velocity: Vector3::zeros(),
            angular: Vector3::zeros(),
        };
        let g = AssistGains::default();
        let none = (Vector3::zeros(), Vector3::zeros());
        let (f, m) = assist(&g, &at(0.0), &at(0.001), none);
        assert!((f.x - g.kp * 0.001).abs() < 1e-9 && m.norm() == 0.0);
        let (f, _) = assist(&g, &at(0.0), &at(1.0), none);
        assert!((f.norm() - g.force_max).abs() < 1e-9);
        let ff = (Vector3::new(0.0, 100.0, 0.0), Vector3::new(0.0, 0.0, -30.0));
        let (f, m) = assist(&g, &at(0.0), &at(0.001), ff);
        assert!((f - Vector3::new(g.kp * 0.001, 100.0, 0.0)).norm() < 1e-9);
        assert!((m - ff.1).norm() < 1e-12);
    }
}
