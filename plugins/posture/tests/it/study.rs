//! (placeholder: owned by the study helper)
