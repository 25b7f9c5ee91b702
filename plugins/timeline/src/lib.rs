//! bip_timeline (placeholder: the owner of this crate writes it).
