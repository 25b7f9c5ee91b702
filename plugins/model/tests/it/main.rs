//! Integration tests of bip_model, one module per area.

mod alloc;
mod common;
mod golden;
mod jacobian;
mod markerset;
mod model_file;
mod urdf;
