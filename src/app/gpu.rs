//! Asks, before any window opens, whether a GPU (or a software Vulkan such as Mesa's lavapipe)
//! can render, so that a machine without one gets one line pointing to `run --headless` instead
//! of the renderer's panic.

/// `Err` with the reason when no graphics adapter is available.
pub fn check_adapter() -> Result<String, String> {
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
    let backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::all());
    let adapters = bevy::tasks::block_on(instance.enumerate_adapters(backends));
    adapters
        .first()
        .map(|a| {
            let info = a.get_info();
            format!("{} ({:?})", info.name, info.backend)
        })
        .ok_or_else(|| {
            "no GPU or Vulkan driver found (on a machine without a GPU, install Mesa's \
             software Vulkan: apt-get install mesa-vulkan-drivers libvulkan1)"
                .to_string()
        })
}
