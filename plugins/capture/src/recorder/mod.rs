//! (placeholder: owned by the recorder helper)
