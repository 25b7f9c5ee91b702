//! (placeholder: owned by the synthetic helper)
