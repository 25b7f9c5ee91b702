//! End-to-end tests of the app (placeholder).
