//! Bevy plugin of bip_posture (placeholder: owned by the app helper).
