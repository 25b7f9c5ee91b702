//! (placeholder: owned by the solver helper)
