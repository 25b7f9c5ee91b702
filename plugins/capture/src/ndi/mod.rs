//! (placeholder: owned by the ndi helper)
