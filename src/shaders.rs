//! WGSL sources, embedded at build time, and their composition.
//!
//! Each kernel family is one `.wgsl` file under `shaders/` (by stage: `shaders/pyramid/`,
//! `shaders/phase/`); shared snippets (complex arithmetic, the FFT layout) live in
//! `shaders/common/`. Snippets hold functions and structs only: no bindings and no markers.
//! A kernel is composed from `const` declarations (sizes, radices, direction), snippets and
//! generated functions, with its bindings declared by name ([`crate::gpu::KernelSource`]) and
//! checked by naga reflection ([`check_bindings`], which lives with [`crate::gpu::KernelSource`]); the driver sees literal sizes and can
//! unroll loops and keep small arrays in registers.

pub use crate::gpu::check_bindings;

/// Complex arithmetic on `vec2<f32>` (and pairs of them as `vec4<f32>`).
pub const COMPLEX: &str = include_str!("../shaders/common/complex.wgsl");
/// Layout of a batched transform (`FftLayout`, `fft_base`, `divmod_small`).
pub const FFT_PARAMS: &str = include_str!("../shaders/common/fft_params.wgsl");
/// Band layout in the full spectrum (`BandParams`, `band_row`, `band_col`).
pub const BAND_INDEX: &str = include_str!("../shaders/pyramid/band_index.wgsl");
/// A band filter's gain evaluated in the kernel (`GainParams`, `band_gain`, `gain_at`).
pub const BAND_GAIN: &str = include_str!("../shaders/pyramid/band_gain.wgsl");
/// Full-frame helpers around the pyramid (`FrameParams`, padding).
pub const FRAME: &str = include_str!("../shaders/pyramid/frame.wgsl");
/// The collapse's accumulate as its own kernel (where a transform cannot take it as a hook).
pub const BAND_ACCUMULATE: &str = include_str!("../shaders/pyramid/band_accumulate.wgsl");
/// `phase_diff` and `PhaseParams`.
pub const PHASE_DIFF: &str = include_str!("../shaders/phase/phase_diff.wgsl");
/// `butterworth_step`.
pub const BUTTERWORTH: &str = include_str!("../shaders/phase/butterworth.wgsl");
/// `butterworth_step2` (two coefficients).
pub const BUTTERWORTH_PAIR: &str = include_str!("../shaders/phase/butterworth_pair.wgsl");
/// `ideal_synth` (the ideal filter's synthesis).
pub const IDEAL: &str = include_str!("../shaders/phase/ideal.wgsl");
/// `ideal_synth2` (two coefficients).
pub const IDEAL_PAIR: &str = include_str!("../shaders/phase/ideal_pair.wgsl");
/// `ideal_accumulate` (the ideal filter's analysis).
pub const IDEAL_ACCUMULATE: &str = include_str!("../shaders/phase/ideal_accumulate.wgsl");
/// `ideal_accumulate2` (two coefficients).
pub const IDEAL_ACCUMULATE_PAIR: &str = include_str!("../shaders/phase/ideal_accumulate_pair.wgsl");
/// `amplified` and `AmpParams`.
pub const AMPLIFY: &str = include_str!("../shaders/phase/amplify.wgsl");
/// Amplitude-weighted Gaussian blur of the filtered phase.
pub const BLUR: &str = include_str!("../shaders/phase/blur.wgsl");
/// Phase-based displacement sums over a region of interest.
pub const PHASE_TRACK: &str = include_str!("../shaders/phase_track.wgsl");
/// The displacement field's `FieldParams`.
pub const FIELD_PARAMS: &str = include_str!("../shaders/field_params.wgsl");
/// Phase-based displacement sums in a window around each of many points.
pub const PHASE_FIELD: &str = include_str!("../shaders/phase_field.wgsl");
/// The phase slopes of a band group's pixels, which the field's windows share.
pub const PHASE_GRAD: &str = include_str!("../shaders/phase_grad.wgsl");
/// Lagrangian magnification's render (`lagrangian_warp.wgsl`).
pub const LAGRANGIAN_WARP: &str = include_str!("../shaders/lagrangian_warp.wgsl");

/// A `const` value to prepend.
#[derive(Clone, Debug)]
pub enum Const {
    /// `const NAME: u32 = Vu;`
    U32(&'static str, u32),
    /// `const NAME: f32 = V;`
    F32(&'static str, f32),
    /// `const NAME: bool = V;`
    Bool(&'static str, bool),
}

impl Const {
    fn render(&self) -> String {
        match self {
            Const::U32(n, v) => format!("const {n}: u32 = {v}u;\n"),
            Const::F32(n, v) => format!("const {n}: f32 = {v:?};\n"),
            Const::Bool(n, v) => format!("const {n}: bool = {v};\n"),
        }
    }
}

/// Concatenate constants, snippets and a kernel body into one WGSL module.
pub fn compose(consts: &[Const], parts: &[&str]) -> String {
    let mut s = String::new();
    for c in consts {
        s.push_str(&c.render());
    }
    for p in parts {
        s.push('\n');
        s.push_str(p);
    }
    s
}

/// Validate a WGSL module with naga; the error names the kernel and is rendered with the
/// offending source line.
pub fn validate(label: &str, source: &str) -> Result<naga::Module, String> {
    let module = naga::front::wgsl::parse_str(source)
        .map_err(|e| format!("{label}: WGSL parse error:\n{}", e.emit_to_string(source)))?;
    let mut validator = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    );
    validator
        .validate(&module)
        .map_err(|e| format!("{label}: validation error:\n{}", e.emit_to_string(source)))?;
    Ok(module)
}
