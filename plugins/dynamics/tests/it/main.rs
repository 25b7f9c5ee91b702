//! Integration tests of bip_dynamics (one binary: one module per subject).

mod alloc;
mod contact;
mod mjcf;
mod rnea;
mod sim;
