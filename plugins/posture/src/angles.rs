//! The pelvis rotations q19..q21 are angles on a circle: unbounded, wrapped to (−π, π], and
//! differences between two of them are taken the short way round.

use std::f64::consts::{PI, TAU};

use bip_model::{NQ, Q};

/// 0-based indices of the pelvis roll, yaw and pitch (q19..q21).
pub const PELVIS_ROTATIONS: [usize; 3] = [18, 19, 20];

/// Whether q index `i` is a wrapped pelvis rotation.
#[inline]
pub fn is_rotation(i: usize) -> bool {
    PELVIS_ROTATIONS.contains(&i)
}

/// `a` wrapped to (−π, π].
#[inline]
pub fn wrap(a: f64) -> f64 {
    if a > -PI && a <= PI {
        return a;
    }
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w <= -PI { w + TAU } else { w }
}

/// Wraps the pelvis rotations of `q` in place.
pub fn wrap_q(q: &mut Q) {
    for i in PELVIS_ROTATIONS {
        q[i] = wrap(q[i]);
    }
}

/// `a − b`, with the pelvis rotations taken the short way round.
pub fn difference(a: &Q, b: &Q) -> Q {
    let mut d = [0.0; NQ];
    for i in 0..NQ {
        d[i] = a[i] - b[i];
    }
    for i in PELVIS_ROTATIONS {
        d[i] = wrap(d[i]);
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wraps_into_the_half_open_interval() {
        assert!((wrap(3.0 * PI) - PI).abs() < 1e-12);
        assert!((wrap(-PI) - PI).abs() < 1e-12);
        assert!((wrap(0.5) - 0.5).abs() < 1e-15);
        assert!((wrap(-7.0) - (-7.0 + TAU)).abs() < 1e-12);
        let mut a = [0.0; NQ];
        let mut b = [0.0; NQ];
        a[19] = PI - 0.1;
        b[19] = -PI + 0.1;
        a[0] = 1.0;
        let d = difference(&a, &b);
        assert!((d[19] + 0.2).abs() < 1e-12 && d[0] == 1.0);
    }
}
