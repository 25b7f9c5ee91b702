//! Integration tests of bip_posture: one binary, one module per area.
mod alloc;
mod qp;
mod solver;
mod trials;
