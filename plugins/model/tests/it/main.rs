//! Integration tests of bip_model, one module per area.

mod common;
mod golden;
mod jacobian;
