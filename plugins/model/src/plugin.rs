//! Bevy plugin of bip_model (placeholder: owned by the app helper).
