//! Integration tests of bip_posture: one binary, one module per area.
mod alloc;
mod foot_flat;
mod qp;
mod solver;
mod trials;
