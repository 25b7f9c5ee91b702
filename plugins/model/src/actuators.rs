//! BIP2000's actuators as far as dynamics needs them: rotor inertias and transmission ratios,
//! reflected to the joints as armature (reference `bip2000-model.md` §1.7, HuMAnS
//! `ModelGeneration.maple` and `ActuatorsData.maple`).
//!
//! The hip frontal, hip transverse and trunk yaw joints have linear ratios in the source. The
//! ankles, knees, hips (sagittal) and the lumbar frontal and sagittal joints are screw-and-rod
//! mechanisms whose ratio depends on the angle; we take the ratio at q = 0 evaluated in the
//! reference (ankle frontal 59, ankle sagittal 93, knee 59, hip sagittal 96). The source gives no
//! evaluated ratio for the lumbar screws (q14, q15); they share the ankle's 4 mm/rev pitch, so we
//! take the ankle sagittal's 93 (an assumption, stated here and in `docs/dynamics.md`).

/// Rotor inertia of the actuator of q1..q15 [kg·m²].
pub const ROTOR_INERTIA: [f64; 15] = [
    3.5e-5, 3.5e-5, 7e-5, 7e-5, 3.5e-5, 3.5e-5, 7e-5, 7e-5, 3.5e-5, 1.8e-5, 3.5e-5, 1.8e-5, 1.8e-5,
    1.8e-5, 1.8e-5,
];

/// Rotor radians per joint radian of q1..q15 (magnitudes; at q = 0 for the screw mechanisms).
pub const GEAR_RATIO: [f64; 15] = [
    59.0, 93.0, 59.0, 96.0, 59.0, 93.0, 59.0, 96.0, 271.16, 203.79, 271.16, 203.79, 191.05, 93.0,
    93.0,
];

/// Armature of q1..q15: rotor inertia × ratio² [kg·m²], the inertia the rotors add to each
/// joint's own diagonal of the mass matrix.
pub fn armature() -> [f64; 15] {
    std::array::from_fn(|i| ROTOR_INERTIA[i] * GEAR_RATIO[i] * GEAR_RATIO[i])
}

#[cfg(test)]
mod tests {
    #[test]
    fn hip_frontal_armature_is_the_reference_figure() {
        // Reference §7.7: about 3.5e-5 · 271² ≈ 2.6 kg·m².
        assert!((super::armature()[8] - 2.57).abs() < 0.01);
    }
}
