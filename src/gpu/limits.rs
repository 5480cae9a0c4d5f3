//! What a plan needs to know about a device, as plain numbers (no wgpu types), so plans can be
//! made and tested without a GPU and for devices that are not here ([`DeviceLimits::gpu_profile`]).

use serde::Serialize;

use crate::error::{Error, Result};

/// Broad class of the adapter, used by planners to pick a recipe.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum AdapterClass {
    /// A CPU implementation such as lavapipe (llvmpipe).
    Cpu,
    /// A real GPU (discrete, integrated or virtual).
    Gpu,
}

/// The device limits plans are made against.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct DeviceLimits {
    /// CPU implementation or GPU.
    pub class: AdapterClass,
    /// Largest buffer, bytes.
    pub max_buffer: u64,
    /// Largest storage-buffer binding, bytes.
    pub max_storage_binding: u64,
    /// Largest uniform-buffer binding, bytes.
    pub max_uniform_binding: u64,
    /// Workgroup (shared) memory per workgroup, bytes.
    pub workgroup_storage: u32,
    /// Largest workgroup, invocations.
    pub max_invocations: u32,
    /// Largest workgroup along x, invocations.
    pub max_workgroup_x: u32,
    /// Largest dispatch per dimension, workgroups.
    pub max_groups_per_dim: u32,
    /// Storage buffers one kernel may bind.
    pub max_storage_buffers: u32,
    /// Uniform buffers one kernel may bind.
    pub max_uniform_buffers: u32,
    /// Alignment of storage binding offsets, bytes.
    pub storage_offset_alignment: u32,
}

impl DeviceLimits {
    /// A fixed profile of a current discrete GPU, for planning on machines without one: 48 KiB
    /// of workgroup memory, 1,024 invocations per workgroup, 2 GiB storage bindings (4 GiB
    /// buffers), 64 KiB uniform bindings, 65,535 workgroups per dimension.
    pub fn gpu_profile() -> DeviceLimits {
        DeviceLimits {
            class: AdapterClass::Gpu,
            max_buffer: 4 << 30,
            max_storage_binding: 2 << 30,
            max_uniform_binding: 64 << 10,
            workgroup_storage: 48 << 10,
            max_invocations: 1024,
            max_workgroup_x: 1024,
            max_groups_per_dim: 65_535,
            max_storage_buffers: 16,
            max_uniform_buffers: 12,
            storage_offset_alignment: 256,
        }
    }

    /// The limits of lavapipe (Mesa's software Vulkan driver, the test device): 128 MiB storage
    /// bindings, 32 KiB workgroup memory, 2 GiB buffers.
    pub fn cpu_profile() -> DeviceLimits {
        DeviceLimits {
            class: AdapterClass::Cpu,
            max_buffer: (2 << 30) - 1,
            max_storage_binding: 128 << 20,
            max_uniform_binding: 64 << 10,
            workgroup_storage: 32 << 10,
            max_invocations: 1024,
            max_workgroup_x: 1024,
            max_groups_per_dim: 65_535,
            max_storage_buffers: 64,
            max_uniform_buffers: 64,
            storage_offset_alignment: 16,
        }
    }

    /// The fixed profile of `class` ([`DeviceLimits::gpu_profile`], [`DeviceLimits::cpu_profile`]).
    pub fn profile(class: AdapterClass) -> DeviceLimits {
        match class {
            AdapterClass::Gpu => DeviceLimits::gpu_profile(),
            AdapterClass::Cpu => DeviceLimits::cpu_profile(),
        }
    }

    /// A dispatch grid for `workgroups` workgroups: `[x, y, 1]` with `x` at most the
    /// per-dimension limit, and the `x` extent kernels need to flatten their invocation id
    /// (`flat = gid.x + gid.y · grid_x · workgroup_size`).
    pub fn grid(&self, workgroups: u64) -> Result<([u32; 3], u32)> {
        let max = self.max_groups_per_dim as u64;
        let g = workgroups.max(1);
        if g <= max {
            return Ok(([g as u32, 1, 1], g as u32));
        }
        let gy = g.div_ceil(max);
        if gy > max {
            return Err(Error::gpu(format!(
                "dispatch of {g} workgroups exceeds the adapter's grid"
            )));
        }
        Ok(([max as u32, gy as u32, 1], max as u32))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_splits_over_the_dimension_limit() {
        let l = DeviceLimits::gpu_profile();
        assert_eq!(l.grid(10).unwrap(), ([10, 1, 1], 10));
        assert_eq!(l.grid(0).unwrap(), ([1, 1, 1], 1));
        assert_eq!(l.grid(65_536).unwrap(), ([65_535, 2, 1], 65_535));
        assert!(l.grid(65_535u64 * 65_535 + 1).is_err());
    }
}
