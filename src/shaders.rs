//! WGSL sources, embedded at build time, and their composition.
//!
//! Each kernel family is one `.wgsl` file under `shaders/`; shared snippets (complex arithmetic,
//! small DFTs, parameter structs) live in `shaders/common/`. A kernel is specialised by
//! prepending `const` declarations (sizes, radices, direction) to its snippets and body, so the
//! driver sees literal sizes and can unroll loops and keep small arrays in registers.

/// Complex arithmetic on `vec2<f32>`.
pub const COMPLEX: &str = include_str!("../shaders/common/complex.wgsl");
/// Small in-register DFTs (radices 2, 3, 4, 5, 7, 8, 16).
pub const DFT: &str = include_str!("../shaders/common/dft.wgsl");
/// Layout of a batched transform (`FftLayout`).
pub const FFT_PARAMS: &str = include_str!("../shaders/common/fft_params.wgsl");
/// One Stockham pass through global memory.
pub const FFT_PASS: &str = include_str!("../shaders/fft_pass.wgsl");
/// A whole FFT in workgroup memory.
pub const FFT_WG: &str = include_str!("../shaders/fft_wg.wgsl");
/// Spectrum ↔ cropped bands of a pyramid level.
pub const BAND: &str = include_str!("../shaders/band.wgsl");
/// Band layout in the full spectrum (`BandParams`, `band_full_index`).
pub const BAND_INDEX: &str = include_str!("../shaders/common/band_index.wgsl");
/// Band load / accumulate hooks of the fused FFT passes.
pub const FFT_BAND_IO: &str = include_str!("../shaders/fft_band_io.wgsl");
/// [`FFT_BAND_IO`]'s load for passes that take two butterflies per invocation.
pub const FFT_BAND_IO_PAIR: &str = include_str!("../shaders/fft_band_io_pair.wgsl");
/// [`FFT_BAND_IO`]'s accumulate for column passes that take two columns per invocation.
pub const FFT_BAND_ACC_PAIR: &str = include_str!("../shaders/fft_band_acc_pair.wgsl");
/// Full-frame load, residual and store around the pyramid.
pub const FRAME: &str = include_str!("../shaders/frame.wgsl");
/// Phase difference, Butterworth IIR, ideal-filter accumulation and synthesis.
pub const PHASE: &str = include_str!("../shaders/phase.wgsl");
/// The ideal filter's bin twiddles for [`PHASE`] as a uniform (binding 5; needs `NBINS_U`).
pub const BINTW_UNIFORM: &str = include_str!("../shaders/common/bintw_uniform.wgsl");
/// [`BINTW_UNIFORM`] as a storage buffer, for bin counts beyond the uniform binding.
pub const BINTW_STORAGE: &str = include_str!("../shaders/common/bintw_storage.wgsl");
/// Temporal-filter state in f32 (accessors used by [`PHASE`]; binding 2, see
/// [`state_at_binding`]).
pub const STATE_F32: &str = include_str!("../shaders/common/state_f32.wgsl");
/// Temporal-filter state packed as binary16 pairs (accessors used by [`PHASE`]).
pub const STATE_F16: &str = include_str!("../shaders/common/state_f16.wgsl");
/// Butterworth state in f32 read two coefficients at a time (the pair passes).
pub const STATE_PAIR_F32: &str = include_str!("../shaders/common/state_pair_f32.wgsl");
/// Butterworth state in binary16 read two coefficients at a time (the pair passes).
pub const STATE_PAIR_F16: &str = include_str!("../shaders/common/state_pair_f16.wgsl");
/// Amplification of the band-passed phase.
pub const AMPLIFY: &str = include_str!("../shaders/amplify.wgsl");
/// `amplified(c, r, dphi, alpha)`, shared by [`AMPLIFY`] and [`FFT_AMPLIFY_IO`].
pub const AMPLIFY_FN: &str = include_str!("../shaders/common/amplify_fn.wgsl");
/// `phase_diff` and `butterworth_step`, shared by [`PHASE`] and [`FFT_PHASE_IO`].
pub const PHASE_FN: &str = include_str!("../shaders/common/phase_fn.wgsl");
/// Phase, Butterworth and amplification hook of the collapse's first fused FFT pass.
pub const FFT_PHASE_IO: &str = include_str!("../shaders/fft_phase_io.wgsl");
/// [`FFT_PHASE_IO`] for passes that take two butterflies per invocation.
pub const FFT_PHASE_IO_PAIR: &str = include_str!("../shaders/fft_phase_io_pair.wgsl");
/// Amplification hook of the collapse's first fused FFT pass.
pub const FFT_AMPLIFY_IO: &str = include_str!("../shaders/fft_amplify_io.wgsl");
/// [`FFT_AMPLIFY_IO`] for passes that take two butterflies per invocation.
pub const FFT_AMPLIFY_IO_PAIR: &str = include_str!("../shaders/fft_amplify_io_pair.wgsl");
/// Amplitude-weighted Gaussian blur of the filtered phase.
pub const BLUR: &str = include_str!("../shaders/blur.wgsl");
/// Phase-based displacement sums over a region of interest.
pub const PHASE_TRACK: &str = include_str!("../shaders/phase_track.wgsl");
/// Bluestein chirp steps.
pub const FFT_BLUESTEIN: &str = include_str!("../shaders/fft_bluestein.wgsl");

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

/// A state snippet ([`STATE_F32`], [`STATE_F16`] or their pair forms) with its buffer at
/// `binding` instead of 2.
pub fn state_at_binding(snippet: &str, binding: u32) -> String {
    const DECL: &str = "@group(0) @binding(2) var<storage, read_write> state";
    assert!(
        snippet.contains(DECL),
        "state snippet lost its binding-2 declaration"
    );
    snippet.replace(
        DECL,
        &format!("@group(0) @binding({binding}) var<storage, read_write> state"),
    )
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
