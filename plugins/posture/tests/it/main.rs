//! Integration tests of bip_posture: one binary, one module per area.
mod solver;
mod study;
