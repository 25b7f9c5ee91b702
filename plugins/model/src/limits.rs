//! Bounds on q: the robot's joint stops and the wider human ranges used to fit people.

use serde::{Deserialize, Serialize};

/// Closed interval `[lo, hi]`; an unbounded side is ±infinity.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bounds {
    pub lo: f64,
    pub hi: f64,
}

impl Bounds {
    /// No bound at all (pelvis translations and rotations).
    pub const FREE: Bounds = Bounds {
        lo: f64::NEG_INFINITY,
        hi: f64::INFINITY,
    };

    /// True when `lo <= x <= hi`.
    pub fn contains(&self, x: f64) -> bool {
        self.lo <= x && x <= self.hi
    }

    /// `x` clamped into the interval.
    pub fn clamp(&self, x: f64) -> f64 {
        x.max(self.lo).min(self.hi)
    }

    /// True when both sides are infinite.
    pub fn is_free(&self) -> bool {
        self.lo == f64::NEG_INFINITY && self.hi == f64::INFINITY
    }
}

/// Which set of limits of the model file to use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum LimitSet {
    /// The robot's joint stops (HuMAnS `RobotTS.cpp`): for replaying on BIP2000.
    Robot,
    /// Human ranges of motion, widened: for fitting people.
    #[default]
    Human,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamps_and_contains() {
        let b = Bounds { lo: -1.0, hi: 2.0 };
        assert_eq!(b.clamp(3.0), 2.0);
        assert_eq!(b.clamp(-3.0), -1.0);
        assert!(b.contains(0.0) && !b.contains(2.5));
        assert!(Bounds::FREE.is_free() && Bounds::FREE.contains(1e300));
    }
}
