//! Integration tests of bip_dynamics (one binary: one module per subject).

mod alloc;
mod contact;
mod rnea;
mod sim;
