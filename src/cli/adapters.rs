//! `skinswarm adapters`: the GPU adapters wgpu sees, with their limits.

use std::process::ExitCode;

/// Runs `adapters`.
pub fn exec() -> anyhow::Result<ExitCode> {
    skinswarm::gpu::backends()?;
    let list = skinswarm::gpu::list_adapters();
    if list.is_empty() {
        println!("no adapters found (install a Vulkan driver, e.g. mesa-vulkan-drivers, or use --backend cpu)");
    }
    for (i, a) in list.iter().enumerate() {
        println!("[{i}] {} ({}, {}, driver {})", a.name, a.backend, a.device_type, a.driver);
        println!(
            "    max_storage_buffer_binding_size {} B, max_buffer_size {} B, {} storage buffers/stage,",
            a.max_storage_buffer_binding_size, a.max_buffer_size, a.max_storage_buffers_per_shader_stage
        );
        println!(
            "    {} workgroups/dimension, {} invocations/workgroup, timestamp queries {}",
            a.max_compute_workgroups_per_dimension,
            a.max_compute_invocations_per_workgroup,
            if a.timestamp_query { "yes" } else { "no" }
        );
    }
    Ok(ExitCode::SUCCESS)
}
