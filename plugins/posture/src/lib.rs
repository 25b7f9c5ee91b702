//! bip_posture (placeholder: the owner of this crate writes it).
