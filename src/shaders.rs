//! WGSL sources, embedded at build time, and their composition.
//!
//! Each kernel family is one `.wgsl` file under `shaders/` (by stage: `shaders/pyramid/`,
//! `shaders/phase/`); shared snippets (complex arithmetic, the FFT layout) live in
//! `shaders/common/`. Snippets hold functions and structs only: no bindings and no markers.
//! A kernel is composed from `const` declarations (sizes, radices, direction), snippets and
//! generated functions, with its bindings declared by name ([`crate::gpu::KernelSource`]) and
//! checked by naga reflection ([`check_bindings`]); the driver sees literal sizes and can
//! unroll loops and keep small arrays in registers.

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

/// Check a composed kernel's bindings by naga reflection: the module validates; its bindings
/// are exactly the declared ones (group 0, in order, by name, in the declared address space);
/// the entry point `main` uses every one of them; read-write storage is written and read-only
/// storage and uniforms are read. A composition that left a hook uncalled or bound a buffer
/// under the wrong name fails here with the kernel's label.
pub fn check_bindings(src: &crate::gpu::KernelSource) -> Result<(), String> {
    use crate::gpu::Access;
    let wgsl = src.wgsl();
    let module = naga::front::wgsl::parse_str(&wgsl).map_err(|e| {
        format!(
            "{}: WGSL parse error:\n{}",
            src.label,
            e.emit_to_string(&wgsl)
        )
    })?;
    let mut validator = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::all(),
    );
    let info = validator.validate(&module).map_err(|e| {
        format!(
            "{}: validation error:\n{}",
            src.label,
            e.emit_to_string(&wgsl)
        )
    })?;
    let ep = module
        .entry_points
        .iter()
        .position(|e| e.name == "main")
        .ok_or_else(|| format!("{}: no entry point main", src.label))?;
    let uses = info.get_entry_point(ep);
    let mut seen = vec![false; src.bindings.len()];
    for (h, g) in module.global_variables.iter() {
        let Some(rb) = &g.binding else { continue };
        let name = g.name.clone().unwrap_or_default();
        let i = rb.binding as usize;
        let decl = src
            .bindings
            .get(i)
            .filter(|d| rb.group == 0 && d.name == name)
            .ok_or_else(|| {
                format!(
                    "{}: binding ({}, {}) {name} is not the declared one",
                    src.label, rb.group, rb.binding
                )
            })?;
        seen[i] = true;
        let space_ok = match (decl.access, g.space) {
            (Access::Uniform, naga::AddressSpace::Uniform) => true,
            (Access::Read, naga::AddressSpace::Storage { access }) => {
                !access.contains(naga::StorageAccess::STORE)
            }
            (Access::ReadWrite, naga::AddressSpace::Storage { access }) => {
                access.contains(naga::StorageAccess::STORE)
            }
            _ => false,
        };
        if !space_ok {
            return Err(format!(
                "{}: binding {name} is not declared {:?}",
                src.label, decl.access
            ));
        }
        let u = uses[h];
        let used = match decl.access {
            Access::ReadWrite => u.contains(naga::valid::GlobalUse::WRITE),
            _ => u.contains(naga::valid::GlobalUse::READ),
        };
        if !used {
            return Err(format!(
                "{}: main does not {} binding {name}",
                src.label,
                if decl.access == Access::ReadWrite {
                    "write"
                } else {
                    "read"
                }
            ));
        }
    }
    if let Some(i) = seen.iter().position(|s| !s) {
        return Err(format!(
            "{}: binding {} is declared but not in the module",
            src.label, src.bindings[i].name
        ));
    }
    Ok(())
}
