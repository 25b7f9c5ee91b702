//! Helpers shared by the integration tests: random postures, the package's directory.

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

/// This package's directory, looked up when the test runs: `cargo test` sets it, and a test
/// binary reused from another checkout that shares the target directory would otherwise read
/// the files of that checkout (or of one since deleted).
pub fn package_dir() -> std::path::PathBuf {
    std::env::var_os("CARGO_MANIFEST_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")))
}
