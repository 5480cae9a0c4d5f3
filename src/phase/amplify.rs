//! Amplification of the band-passed phase: `c · exp(iα·φ̃)` per coefficient (with
//! attenuation, the reference coefficient's direction at `c`'s magnitude), for each α of a
//! magnification. Runs inside the phase stage's hooks (`shaders/phase/amplify.wgsl`).

use bytemuck::{Pod, Zeroable};

use crate::error::Result;
use crate::gpu::{Access, BindingDecl, Gpu, GpuBuffer};
use crate::shaders;

/// Host twin of WGSL `AmpParams` (`shaders/phase/amplify.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct AmpParams {
    /// Magnification factor α.
    pub alpha: f32,
    /// Padding.
    pub pad0: u32,
    /// Padding.
    pub pad1: u32,
    /// Padding.
    pub pad2: u32,
}

/// WGSL: `ATTENUATE`, `AmpParams`, `amplified(c, r, d, alpha)`.
pub fn code(attenuate: bool) -> String {
    format!("const ATTENUATE: bool = {attenuate};\n{}", shaders::AMPLIFY)
}

/// The binding [`code`] reads α from.
pub fn binding() -> BindingDecl {
    BindingDecl::new("amp_params", "AmpParams", Access::Uniform)
}

/// The amplification of one magnification: its α values and whether other motion is removed.
pub struct Amplify {
    /// Remove motion outside the band.
    pub attenuate: bool,
    alphas: Vec<f64>,
    params: Vec<GpuBuffer>,
}

impl std::fmt::Debug for Amplify {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Amplify")
            .field("alphas", &self.alphas)
            .field("attenuate", &self.attenuate)
            .finish()
    }
}

impl Amplify {
    /// One uniform per α.
    pub fn new(gpu: &Gpu, alphas: &[f64], attenuate: bool) -> Result<Amplify> {
        let params = alphas
            .iter()
            .map(|&a| {
                gpu.buffer_from(
                    "amplify params",
                    &[AmpParams {
                        alpha: a as f32,
                        ..Default::default()
                    }],
                )
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(Amplify {
            attenuate,
            alphas: alphas.to_vec(),
            params,
        })
    }

    /// The magnification factors.
    pub fn alphas(&self) -> &[f64] {
        &self.alphas
    }

    /// The uniform of α number `a`.
    pub fn params(&self, a: usize) -> &GpuBuffer {
        &self.params[a]
    }
}
