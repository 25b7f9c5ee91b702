//! Helpers shared by the integration tests: random postures.

use bip_model::{NOMINAL_DIMS, NQ, Q, standing};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A reproducible random generator.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A random posture: joints within ±0.6 rad, pelvis anywhere near the origin, rotations
/// within ±π, dimensions within ±20 % of nominal.
pub fn random_q(rng: &mut impl Rng) -> Q {
    let mut q = standing();
    for v in q.iter_mut().take(15) {
        *v = rng.random_range(-0.6..0.6);
    }
    for v in q.iter_mut().take(18).skip(15) {
        *v = rng.random_range(-0.5..0.5);
    }
    for v in q.iter_mut().take(21).skip(18) {
        *v = rng.random_range(-3.1..3.1);
    }
    for (k, v) in q.iter_mut().skip(NQ - 4).enumerate() {
        *v = NOMINAL_DIMS[k] * rng.random_range(0.8..1.2);
    }
    q
}
