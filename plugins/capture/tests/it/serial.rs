//! (placeholder: owned by the serial helper)
