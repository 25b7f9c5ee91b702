//! Quantities that are affine in q: `value = c + Σ coef_k · q_k`.
//!
//! Every length and angle of the Khalil-Kleinfinger table is stored this way (a joint angle is
//! `θ0 ± q_i`, a segment length is a body dimension `q_k`), so the forward kinematics is generic
//! and the Jacobian only has to chain the partial derivatives by the coefficients.

use crate::{NQ, Q};

/// Most q entries one affine quantity may depend on (pelvis height uses four).
pub const MAX_TERMS: usize = 4;

/// `c + Σ coef · q[index]` with at most [`MAX_TERMS`] terms, stored inline (no allocation).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Affine {
    /// Constant part.
    pub c: f64,
    terms: [(usize, f64); MAX_TERMS],
    n: usize,
}

/// Why a term could not be added to an [`Affine`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum AffineError {
    /// The q index is not in `0..NQ`.
    #[error("q index {index} (0-based) is outside 0..{NQ}")]
    BadIndex { index: usize },
    /// More than [`MAX_TERMS`] distinct q entries.
    #[error("more than {MAX_TERMS} q terms")]
    TooManyTerms,
}

impl Affine {
    /// A constant.
    pub const fn constant(c: f64) -> Self {
        Self {
            c,
            terms: [(0, 0.0); MAX_TERMS],
            n: 0,
        }
    }

    /// Adds `coef · q[index]` (0-based index); a repeated index accumulates.
    pub fn add_term(&mut self, index: usize, coef: f64) -> Result<(), AffineError> {
        if index >= NQ {
            return Err(AffineError::BadIndex { index });
        }
        if let Some(t) = self.terms[..self.n].iter_mut().find(|t| t.0 == index) {
            t.1 += coef;
            return Ok(());
        }
        if self.n == MAX_TERMS {
            return Err(AffineError::TooManyTerms);
        }
        self.terms[self.n] = (index, coef);
        self.n += 1;
        Ok(())
    }

    /// The `(0-based q index, coefficient)` terms.
    pub fn terms(&self) -> &[(usize, f64)] {
        &self.terms[..self.n]
    }

    /// True when the value does not depend on q.
    pub fn is_constant(&self) -> bool {
        self.n == 0
    }

    /// The value at `q`.
    #[inline]
    pub fn eval(&self, q: &Q) -> f64 {
        self.terms[..self.n]
            .iter()
            .fold(self.c, |acc, &(i, k)| acc + k * q[i])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn evaluates_and_merges_terms() {
        let mut a = Affine::constant(0.5);
        a.add_term(2, 1.0).unwrap();
        a.add_term(2, 1.0).unwrap();
        a.add_term(24, -1.0).unwrap();
        let mut q = [0.0; NQ];
        q[2] = 0.25;
        q[24] = 1.0;
        assert_eq!(a.terms().len(), 2);
        assert!((a.eval(&q) - 0.0).abs() < 1e-15);
        assert_eq!(
            a.add_term(NQ, 1.0),
            Err(AffineError::BadIndex { index: NQ })
        );
    }

    #[test]
    fn refuses_too_many_terms() {
        let mut a = Affine::constant(0.0);
        for i in 0..MAX_TERMS {
            a.add_term(i, 1.0).unwrap();
        }
        assert_eq!(a.add_term(MAX_TERMS, 1.0), Err(AffineError::TooManyTerms));
    }
}
