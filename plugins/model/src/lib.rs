//! bip_model (placeholder: the owner of this crate writes it).
