//! Bevy plugin of bip_capture (placeholder: owned by the app helper).
