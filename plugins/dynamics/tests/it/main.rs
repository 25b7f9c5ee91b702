//! Integration tests of bip_dynamics (one binary: one module per subject).

mod rnea;
mod sim;
