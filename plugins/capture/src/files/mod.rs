//! (placeholder: owned by the files helper)
