//! The phase stage: phase difference to the reference frame, the temporal band-pass (streaming
//! Butterworth or the ideal DFT mask), the amplitude-weighted blur ([`blur`]) and the
//! amplification ([`amplify`]), on the GPU.
//!
//! This stage owns the temporal filter's state and its layout ([`StateLayout`], f32 or f16),
//! the reference coefficients and the filtered phase. It runs as its own kernel
//! ([`PhaseStage::encode`]) or inside the pyramid's band transforms, as a load hook of the
//! collapse ([`PhaseStage::fused_load`]), the round-trip hook between the build's and the
//! collapse's column transforms ([`PhaseStage::fused_between`]), or the ideal filter's
//! accumulation as a store hook of the build ([`PhaseStage::accumulate_store`]). Every hook is
//! WGSL composed from `shaders/phase/` and generated accessors; its bindings are `ph_*` and
//! `amp_*`.

pub mod amplify;
pub mod blur;

use std::fmt::Write;
use std::sync::Arc;

use bytemuck::{Pod, Zeroable};
use serde::Serialize;

use crate::error::{Error, Result};
use crate::fft::{Hook, HookCode, HookTraffic};
use crate::gpu::{
    Access, Batch, BindingDecl, Bindings, Gpu, GpuBuffer, Kernel, KernelSource, Slice, Traffic,
};
use crate::shaders;
use amplify::Amplify;

/// Invocations per workgroup of the standalone phase kernel.
pub const WG_X: u32 = 64;

/// Host twin of WGSL `PhaseParams` (`shaders/phase/phase_diff.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
pub struct PhaseParams {
    /// Coefficients of the band group.
    pub n: u32,
    /// Dispatch grid x extent (standalone kernel).
    pub grid_x: u32,
    /// Padding.
    pub pad0: u32,
    /// Synthesis scale (2/T for the ideal filter).
    pub scale: f32,
}

/// How the streaming filter's state is stored on the GPU (arithmetic is always f32).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum StatePrecision {
    /// 32-bit floats.
    #[default]
    F32,
    /// IEEE binary16, two per u32 (`pack2x16float`, core WGSL: every adapter). Butterworth only.
    F16,
}

/// Where the filter state of a band group lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum StateLayout {
    /// One buffer: section (or bin) s of coefficient i at `s·n + i`.
    Interleaved,
    /// One buffer per Butterworth section (for groups whose state exceeds one binding).
    PerSection,
}

/// The temporal filter the stage runs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub enum Filter {
    /// Streaming Butterworth: biquad sections (b0, b1, b2, a1, a2).
    Butterworth {
        /// Sections.
        sections: Vec<[f64; 5]>,
    },
    /// The ideal DFT mask: the kept positive bins j (0 < j < T/2) of a `clip_len`-frame clip.
    Ideal {
        /// Kept bins.
        bins: Vec<usize>,
        /// Frames in the clip.
        clip_len: usize,
    },
}

impl Filter {
    /// Values per coefficient kept in the state (Butterworth sections, ideal bins).
    pub fn depth(&self) -> usize {
        match self {
            Filter::Butterworth { sections } => sections.len(),
            Filter::Ideal { bins, .. } => bins.len(),
        }
    }
}

/// Everything that defines the stage's kernels.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PhaseSpec {
    /// The temporal filter.
    pub filter: Filter,
    /// State storage precision (f16: Butterworth only).
    pub precision: StatePrecision,
    /// State layout.
    pub layout: StateLayout,
    /// The ideal filter's bin twiddles in a uniform (one vec4 per bin) rather than storage.
    pub bintw_uniform: bool,
}

impl PhaseSpec {
    /// Bytes of state per coefficient.
    pub fn state_bytes_per_coefficient(&self) -> u64 {
        let d = self.filter.depth() as u64;
        match (&self.filter, self.precision) {
            (Filter::Butterworth { .. }, StatePrecision::F16) => 4 * d,
            _ => 8 * d,
        }
    }

    /// Bytes a fused Butterworth step or ideal synthesis reads and writes of the state, per
    /// coefficient per frame.
    pub fn state_traffic(&self) -> Traffic {
        let b = self.state_bytes_per_coefficient();
        match self.filter {
            Filter::Butterworth { .. } => Traffic {
                read: b,
                written: b,
            },
            Filter::Ideal { .. } => Traffic {
                read: b,
                written: 0,
            },
        }
    }
}

/// What a phase computation needs per coefficient as hook traffic.
fn traffic(read: u64, written: u64) -> HookTraffic {
    HookTraffic {
        per_element: Traffic { read, written },
        ..Default::default()
    }
}

/// Where the filtered phase of a hook comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// The temporal filter, run now (Butterworth update or ideal synthesis).
    Filter,
    /// The stored filtered phase of an earlier [`PhaseStage::encode`] (and blur).
    Stored,
}

/// Bytes per coefficient of [`PhaseStage::fused_load`]: the coefficient, the reference where
/// needed, and the filtered phase (the filter's state, or the stored phase).
pub fn fused_load_traffic(spec: &PhaseSpec, source: Source, attenuate: bool) -> HookTraffic {
    let st = spec.filtered_traffic(source);
    let r = if spec.needs_reference(source, attenuate) {
        8
    } else {
        0
    };
    traffic(8 + r + st.read, st.written)
}

/// Bytes per coefficient of [`PhaseStage::fused_between`].
pub fn fused_between_traffic(spec: &PhaseSpec, attenuate: bool) -> HookTraffic {
    let st = spec.state_traffic();
    let r = if spec.needs_reference(Source::Filter, attenuate) {
        8
    } else {
        0
    };
    traffic(r + st.read, st.written)
}

/// Bytes per coefficient of [`PhaseStage::accumulate_store`]: the reference and the bins read
/// and written.
pub fn accumulate_store_traffic(spec: &PhaseSpec) -> HookTraffic {
    let st = spec.state_bytes_per_coefficient();
    traffic(8 + st, st)
}

/// Bytes the standalone kernel moves over `n` coefficients.
pub fn kernel_traffic(spec: &PhaseSpec, n: usize, op: PhaseOp) -> Traffic {
    let n = n as u64;
    let st = spec.state_bytes_per_coefficient();
    match (op, &spec.filter) {
        (PhaseOp::Filter, Filter::Butterworth { .. }) => Traffic {
            read: n * (16 + st),
            written: n * (st + 4),
        },
        (PhaseOp::Accumulate, _) => Traffic {
            read: n * (16 + st),
            written: n * st,
        },
        (PhaseOp::Filter, Filter::Ideal { .. }) => Traffic {
            read: n * st,
            written: n * 4,
        },
    }
}

/// One group's buffers.
struct PhaseGroup {
    n: usize,
    layout: StateLayout,
    refc: GpuBuffer,
    /// Interleaved: one buffer; per section: one per section.
    state: Vec<GpuBuffer>,
    dphi: GpuBuffer,
    params: GpuBuffer,
    groups: [u32; 3],
}

/// The phase stage of a magnifier: per band group, the reference coefficients, the filter
/// state and the filtered phase, and the kernels that use them.
pub struct PhaseStage {
    spec: PhaseSpec,
    sos: GpuBuffer,
    bintw: GpuBuffer,
    groups: Vec<PhaseGroup>,
}

impl std::fmt::Debug for PhaseStage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PhaseStage")
            .field("spec", &self.spec)
            .finish()
    }
}

/// The biquad sections as the uniform `ph_sos`: section s is (b0, b1, b2, a1) at 2s and
/// (a2, 0, 0, 0) at 2s + 1, then two vec4 of padding (never empty).
pub fn sos_uniform(sections: &[[f64; 5]]) -> Vec<[f32; 4]> {
    let mut sos = Vec::new();
    for s in sections {
        sos.push([s[0], s[1], s[2], s[3]].map(|v| v as f32));
        sos.push([s[4] as f32, 0.0, 0.0, 0.0]);
    }
    sos.extend([[0.0; 4]; 2]);
    sos
}

impl PhaseSpec {
    /// Code shared by the hooks and kernels: phase difference, the filter (when `source` runs
    /// it) and its bindings.
    fn common(
        &self,
        source: Source,
        pair: bool,
        analysis: bool,
    ) -> (Vec<String>, Vec<BindingDecl>) {
        let mut parts = vec![shaders::PHASE_DIFF.to_string()];
        let mut b = Vec::new();
        if source == Source::Filter {
            let (code, fb) = self.filter_code(pair, analysis);
            parts.push(code);
            b.extend(fb);
        } else {
            b.push(BindingDecl::new(
                if pair { "ph_dphi2" } else { "ph_dphi" },
                if pair {
                    "array<vec2<f32>>"
                } else {
                    "array<f32>"
                },
                Access::Read,
            ));
        }
        (parts, b)
    }

    /// The code of [`PhaseStage::fused_load`] (one- or two-element form).
    pub fn fused_load_code(&self, source: Source, attenuate: bool, pair: bool) -> HookCode {
        let (mut parts, mut b) = self.common(source, pair, false);
        parts.push(amplify::code(attenuate));
        b.push(amplify::binding());
        let needs_r = self.needs_reference(source, attenuate);
        let f = self.filtered(source, pair);
        let (ty, coef_ty, refc_name) = if pair {
            ("vec4<f32>", "array<vec4<f32>>", "ph_refc2")
        } else {
            ("vec2<f32>", "array<vec2<f32>>", "ph_refc")
        };
        b.push(BindingDecl::new("ph_coef", coef_ty, Access::Read));
        let r = if needs_r {
            b.push(BindingDecl::new(refc_name, coef_ty, Access::Read));
            if pair {
                format!("{refc_name}[e >> 1u]")
            } else {
                format!("{refc_name}[e]")
            }
        } else {
            format!("{ty}()")
        };
        let glue = if pair {
            format!(
                "fn hook_load2(e: u32, qa: u32, ia: u32, qb: u32, ib: u32) -> vec4<f32> {{\n    let c = ph_coef[e >> 1u];\n    let r = {r};\n    let d = {f};\n    return vec4<f32>(amplified(c.xy, r.xy, d.x, amp_params.alpha), amplified(c.zw, r.zw, d.y, amp_params.alpha));\n}}\n"
            )
        } else {
            format!(
                "fn hook_load(e: u32, q: u32, i: u32) -> vec2<f32> {{\n    let c = ph_coef[e];\n    let r = {r};\n    return amplified(c, r, {f}, amp_params.alpha);\n}}\n"
            )
        };
        hook_code(
            &format!("phase-amplify-{source:?}").to_lowercase(),
            parts,
            glue,
            b,
        )
    }

    /// The code of [`PhaseStage::fused_between`].
    pub fn fused_between_code(&self, attenuate: bool) -> HookCode {
        let (mut parts, mut b) = self.common(Source::Filter, false, false);
        parts.push(amplify::code(attenuate));
        b.push(amplify::binding());
        let needs_r = self.needs_reference(Source::Filter, attenuate);
        if needs_r {
            b.push(BindingDecl::new(
                "ph_refc",
                "array<vec2<f32>>",
                Access::Read,
            ));
        }
        let r = if needs_r { "ph_refc[e]" } else { "vec2<f32>()" };
        let f = self.filtered(Source::Filter, false);
        let glue = format!(
            "fn hook_between(e: u32, q: u32, i: u32, c: vec2<f32>) -> vec2<f32> {{\n    let r = {r};\n    return amplified(c, r, {f}, amp_params.alpha);\n}}\n"
        );
        hook_code("phase-amplify", parts, glue, b)
    }

    /// The code of [`PhaseStage::accumulate_store`] (ideal filter only); with `keep` the
    /// hook also writes each coefficient to `ph_keep` (the frame's cache slot).
    pub fn accumulate_store_code(&self, pair: bool, keep: bool) -> HookCode {
        let (parts, mut b) = self.common(Source::Filter, pair, true);
        let glue = if pair {
            b.push(BindingDecl::new(
                "ph_refc2",
                "array<vec4<f32>>",
                Access::Read,
            ));
            let k = if keep {
                b.push(BindingDecl::new(
                    "ph_keep4",
                    "array<vec4<f32>>",
                    Access::ReadWrite,
                ));
                "    ph_keep4[e >> 1u] = c;\n"
            } else {
                ""
            };
            format!(
                "fn hook_store2(e: u32, qa: u32, ia: u32, qb: u32, ib: u32, c: vec4<f32>) {{\n    let r = ph_refc2[e >> 1u];\n    ideal_accumulate2(vec2<f32>(phase_diff(c.xy, r.xy), phase_diff(c.zw, r.zw)), e);\n{k}}}\n"
            )
        } else {
            b.push(BindingDecl::new(
                "ph_refc",
                "array<vec2<f32>>",
                Access::Read,
            ));
            let k = if keep {
                b.push(BindingDecl::new(
                    "ph_keep",
                    "array<vec2<f32>>",
                    Access::ReadWrite,
                ));
                "    ph_keep[e] = c;\n"
            } else {
                ""
            };
            format!(
                "fn hook_store(e: u32, q: u32, i: u32, c: vec2<f32>) {{\n    ideal_accumulate(phase_diff(c, ph_refc[e]), e);\n{k}}}\n"
            )
        };
        let label = if keep {
            "ideal-accumulate-keep"
        } else {
            "ideal-accumulate"
        };
        hook_code(label, parts, glue, b)
    }

    /// The standalone kernel of `op`: store the filtered phase (Butterworth step or ideal
    /// synthesis), or accumulate the ideal filter's bins.
    pub fn kernel_source(&self, op: PhaseOp) -> KernelSource {
        let (parts, mut b) = self.common(Source::Filter, false, op == PhaseOp::Accumulate);
        if !b.iter().any(|d| d.name == "ph_params") {
            b.push(BindingDecl::new(
                "ph_params",
                "PhaseParams",
                Access::Uniform,
            ));
        }
        let ideal = matches!(self.filter, Filter::Ideal { .. });
        let (label, stmt) = match (op, ideal) {
            (PhaseOp::Filter, false) => {
                b.push(BindingDecl::new(
                    "ph_coef",
                    "array<vec2<f32>>",
                    Access::Read,
                ));
                b.push(BindingDecl::new(
                    "ph_refc",
                    "array<vec2<f32>>",
                    Access::Read,
                ));
                b.push(BindingDecl::new("ph_dphi", "array<f32>", Access::ReadWrite));
                (
                    "butterworth",
                    "ph_dphi[e] = butterworth_step(phase_diff(ph_coef[e], ph_refc[e]), e);",
                )
            }
            (PhaseOp::Accumulate, _) => {
                b.push(BindingDecl::new(
                    "ph_coef",
                    "array<vec2<f32>>",
                    Access::Read,
                ));
                b.push(BindingDecl::new(
                    "ph_refc",
                    "array<vec2<f32>>",
                    Access::Read,
                ));
                (
                    "ideal accumulate",
                    "ideal_accumulate(phase_diff(ph_coef[e], ph_refc[e]), e);",
                )
            }
            (PhaseOp::Filter, true) => {
                b.push(BindingDecl::new("ph_dphi", "array<f32>", Access::ReadWrite));
                ("ideal synthesis", "ph_dphi[e] = ideal_synth(e);")
            }
        };
        let mut body = String::from(shaders::COMPLEX);
        for p in parts {
            body.push('\n');
            body.push_str(&p);
        }
        let _ = write!(
            body,
            "\n@compute @workgroup_size({WG_X})\nfn main(@builtin(global_invocation_id) gid: vec3<u32>) {{\n    let e = gid.x + gid.y * (ph_params.grid_x * {WG_X}u);\n    if (e >= ph_params.n) {{\n        return;\n    }}\n    {stmt}\n}}\n"
        );
        KernelSource {
            label: format!("phase {label}"),
            body,
            bindings: b,
        }
    }

    fn nsec(&self) -> usize {
        match &self.filter {
            Filter::Butterworth { sections } => sections.len(),
            _ => 0,
        }
    }

    fn nbins(&self) -> usize {
        match &self.filter {
            Filter::Ideal { bins, .. } => bins.len(),
            _ => 0,
        }
    }

    fn f16(&self) -> bool {
        self.precision == StatePrecision::F16
    }

    /// Constants, filter functions and state accessors, with the bindings they use; `pair`:
    /// the two-coefficient forms.
    fn filter_code(&self, pair: bool, analysis: bool) -> (String, Vec<BindingDecl>) {
        let mut s = String::new();
        let mut b = Vec::new();
        let nsec = self.nsec();
        let nbins = self.nbins();
        let _ = writeln!(
            s,
            "const NSEC: u32 = {nsec}u;\nconst NBINS: u32 = {nbins}u;"
        );
        // The interleaved state is indexed with the group's coefficient count; the ideal
        // synthesis scales by 2/T.
        if self.layout == StateLayout::Interleaved || matches!(self.filter, Filter::Ideal { .. }) {
            b.push(BindingDecl::new(
                "ph_params",
                "PhaseParams",
                Access::Uniform,
            ));
        }
        match &self.filter {
            Filter::Butterworth { .. } => {
                b.push(BindingDecl::new(
                    "ph_sos",
                    format!("array<vec4<f32>, {}>", 2 * nsec + 2),
                    Access::Uniform,
                ));
                s.push_str(&self.state_accessors(pair, true, &mut b));
                s.push_str(if pair {
                    shaders::BUTTERWORTH_PAIR
                } else {
                    shaders::BUTTERWORTH
                });
            }
            Filter::Ideal { .. } => {
                let nb = nbins.max(1);
                if self.bintw_uniform {
                    b.push(BindingDecl::new(
                        "ph_bintw",
                        format!("array<vec4<f32>, {nb}>"),
                        Access::Uniform,
                    ));
                    s.push_str("fn bin_tw(b: u32) -> vec2<f32> {\n    return ph_bintw[b].xy;\n}\n");
                } else {
                    b.push(BindingDecl::new(
                        "ph_bintw",
                        "array<vec2<f32>>",
                        Access::Read,
                    ));
                    s.push_str("fn bin_tw(b: u32) -> vec2<f32> {\n    return ph_bintw[b];\n}\n");
                }
                s.push_str(&self.state_accessors(pair, analysis, &mut b));
                s.push_str(match (pair, analysis) {
                    (false, false) => shaders::IDEAL,
                    (true, false) => shaders::IDEAL_PAIR,
                    (false, true) => shaders::IDEAL_ACCUMULATE,
                    (true, true) => shaders::IDEAL_ACCUMULATE_PAIR,
                });
            }
        }
        (s, b)
    }

    /// Accessors of the state: `load_z/store_z(s, i)` (Butterworth) or `acc_get/acc_set(b, i)`
    /// (ideal), and with `pair` their two-coefficient forms. Declares `ph_state` (or
    /// `ph_state{s}` per section).
    fn state_accessors(&self, pair: bool, writable: bool, b: &mut Vec<BindingDecl>) -> String {
        let ideal = matches!(self.filter, Filter::Ideal { .. });
        let f16 = self.f16() && !ideal;
        let nsec = self.nsec();
        let mut s = String::new();
        let elem = match (f16, pair) {
            (false, false) => "array<vec2<f32>>",
            (false, true) => "array<vec4<f32>>",
            (true, false) => "array<u32>",
            (true, true) => "array<vec2<u32>>",
        };
        let (get, put) = match (f16, pair) {
            (false, _) => ("v", "z"),
            (true, false) => ("unpack2x16float(v)", "pack2x16float(z)"),
            (true, true) => (
                "vec4<f32>(unpack2x16float(v.x), unpack2x16float(v.y))",
                "vec2<u32>(pack2x16float(z.xy), pack2x16float(z.zw))",
            ),
        };
        let per_section = self.layout == StateLayout::PerSection && !ideal;
        let index = |single: &str| -> String {
            match (per_section, pair) {
                (false, false) => format!("{single} * ph_params.n + i"),
                (false, true) => format!("({single} * ph_params.n + i) >> 1u"),
                (true, false) => "i".to_string(),
                (true, true) => "i >> 1u".to_string(),
            }
        };
        let access = if writable {
            Access::ReadWrite
        } else {
            Access::Read
        };
        if per_section {
            for k in 0..nsec {
                b.push(BindingDecl::new(format!("ph_state{k}"), elem, access));
            }
        } else {
            b.push(BindingDecl::new("ph_state", elem, access));
        }
        let ty = if pair { "vec4<f32>" } else { "vec2<f32>" };
        let (load_name, store_name) = if ideal {
            if pair {
                ("acc_get_pair", "acc_set_pair")
            } else {
                ("acc_get", "acc_set")
            }
        } else if pair {
            ("load_z_pair", "store_z_pair")
        } else {
            ("load_z", "store_z")
        };
        let at = index("s");
        if per_section {
            let mut lo = String::new();
            let mut st = String::new();
            for k in 0..nsec {
                let _ = writeln!(lo, "        case {k}u: {{ v = ph_state{k}[{at}]; }}");
                let _ = writeln!(st, "        case {k}u: {{ ph_state{k}[{at}] = {put}; }}");
            }
            let vty = match (f16, pair) {
                (false, false) => "vec2<f32>",
                (false, true) => "vec4<f32>",
                (true, false) => "u32",
                (true, true) => "vec2<u32>",
            };
            let _ = write!(
                s,
                "fn {load_name}(s: u32, i: u32) -> {ty} {{\n    var v: {vty};\n    switch s {{\n{lo}        default: {{}}\n    }}\n    return {get};\n}}\n"
            );
            if writable {
                let _ = write!(
                    s,
                    "fn {store_name}(s: u32, i: u32, z: {ty}) {{\n    switch s {{\n{st}        default: {{}}\n    }}\n}}\n"
                );
            }
        } else {
            let _ = write!(
                s,
                "fn {load_name}(s: u32, i: u32) -> {ty} {{\n    let v = ph_state[{at}];\n    return {get};\n}}\n"
            );
            if writable {
                let _ = write!(
                    s,
                    "fn {store_name}(s: u32, i: u32, z: {ty}) {{\n    ph_state[{at}] = {put};\n}}\n"
                );
            }
        }
        s
    }

    /// The filtered-phase expression of coefficient `e` with value `c` and reference `r` (one
    /// element), or of `e`, `e + 1` (`pair`, vec4 values, result vec2).
    fn filtered(&self, source: Source, pair: bool) -> &'static str {
        match (source, &self.filter, pair) {
            (Source::Stored, _, false) => "ph_dphi[e]",
            (Source::Stored, _, true) => "ph_dphi2[e >> 1u]",
            (Source::Filter, Filter::Butterworth { .. }, false) => {
                "butterworth_step(phase_diff(c, r), e)"
            }
            (Source::Filter, Filter::Butterworth { .. }, true) => {
                "butterworth_step2(vec2<f32>(phase_diff(c.xy, r.xy), phase_diff(c.zw, r.zw)), e)"
            }
            (Source::Filter, Filter::Ideal { .. }, false) => "ideal_synth(e)",
            (Source::Filter, Filter::Ideal { .. }, true) => "ideal_synth2(e)",
        }
    }

    /// Whether the filtered phase needs the reference coefficient (Butterworth does; so does
    /// the amplification with attenuation).
    fn needs_reference(&self, source: Source, attenuate: bool) -> bool {
        attenuate || (source == Source::Filter && matches!(self.filter, Filter::Butterworth { .. }))
    }

    /// Bytes per coefficient the filtered phase costs (state, or the stored phase).
    fn filtered_traffic(&self, source: Source) -> Traffic {
        match source {
            Source::Stored => Traffic {
                read: 4,
                written: 0,
            },
            Source::Filter => self.state_traffic(),
        }
    }
}

/// A hook's WGSL around the stage's functions: constants, phase difference, filter, the
/// amplification, then `glue` (the hook functions), with the bindings in order.
fn hook_code(
    label: &str,
    parts: Vec<String>,
    glue: String,
    bindings: Vec<BindingDecl>,
) -> HookCode {
    let mut functions = String::new();
    for p in parts {
        functions.push_str(&p);
        functions.push('\n');
    }
    functions.push_str(&glue);
    HookCode {
        label: label.into(),
        functions,
        bindings,
    }
}

impl PhaseStage {
    /// Buffers for band groups of `counts[g]` coefficients with state in `layouts[g]` (only
    /// `active[g]` ones get state).
    pub fn new(
        gpu: &Gpu,
        spec: PhaseSpec,
        counts: &[usize],
        layouts: &[StateLayout],
        active: &[bool],
    ) -> Result<PhaseStage> {
        if spec.precision == StatePrecision::F16 && matches!(spec.filter, Filter::Ideal { .. }) {
            return Err(Error::param(
                "state-precision",
                "f16 state is for the streaming Butterworth filter (the ideal filter's DFT \
                 accumulators need f32); use --temporal butterworth or --state-precision f32",
            ));
        }
        let sections = match &spec.filter {
            Filter::Butterworth { sections } => sections.clone(),
            _ => Vec::new(),
        };
        let sos = gpu.buffer_from("biquad sections", &sos_uniform(&sections))?;
        let nb = spec.nbins().max(1);
        let bintw = gpu.buffer(
            "ideal bin twiddles",
            (nb * if spec.bintw_uniform { 16 } else { 8 }) as u64,
        )?;
        let scale = match &spec.filter {
            Filter::Ideal { clip_len, bins } if !bins.is_empty() => 2.0 / *clip_len as f32,
            _ => 1.0,
        };
        let mut groups = Vec::with_capacity(counts.len());
        for ((&n, &layout), &on) in counts.iter().zip(layouts).zip(active) {
            let refc = gpu.buffer("reference coefficients", (n * 8) as u64)?;
            let per = spec.state_bytes_per_coefficient();
            let state = if !on {
                vec![gpu.buffer("temporal state (inactive)", 8)?]
            } else if layout == StateLayout::PerSection {
                let sec = per / spec.nsec().max(1) as u64;
                (0..spec.nsec())
                    .map(|_| gpu.buffer("temporal state section", n as u64 * sec))
                    .collect::<Result<Vec<_>>>()?
            } else {
                vec![gpu.buffer("temporal state", (n as u64 * per).max(8))?]
            };
            let dphi = gpu.buffer("filtered phase", (n * 4) as u64)?;
            let (grid, gx) = gpu.grid((n as u64).div_ceil(WG_X as u64))?;
            let params = gpu.buffer_from(
                "phase params",
                &[PhaseParams {
                    n: n as u32,
                    grid_x: gx,
                    pad0: 0,
                    scale,
                }],
            )?;
            groups.push(PhaseGroup {
                n,
                layout,
                refc,
                state,
                dphi,
                params,
                groups: grid,
            });
        }
        Ok(PhaseStage {
            spec,
            sos,
            bintw,
            groups,
        })
    }

    /// The stage's specification.
    pub fn spec(&self) -> &PhaseSpec {
        &self.spec
    }

    /// The specification of group `g` (its own state layout).
    pub fn spec_of(&self, g: usize) -> PhaseSpec {
        PhaseSpec {
            layout: self.groups[g].layout,
            ..self.spec.clone()
        }
    }

    /// Group `g`'s reference coefficients (copied from a plain build of the reference frame).
    pub fn reference(&self, g: usize) -> &GpuBuffer {
        &self.groups[g].refc
    }

    /// Group `g`'s filtered phase, where [`PhaseStage::encode`] stored it.
    pub fn filtered_phase(&self, g: usize) -> &GpuBuffer {
        &self.groups[g].dphi
    }

    /// Device bytes of the stage.
    pub fn device_bytes(&self) -> u64 {
        self.groups
            .iter()
            .map(|g| g.refc.size() + g.dphi.size() + g.state.iter().map(|s| s.size()).sum::<u64>())
            .sum()
    }

    /// Write the ideal filter's bin twiddles for frame `t`: `exp(sign·2πi·j·t/T)` per kept bin
    /// (sign −1 for the analysis, +1 for the synthesis).
    pub fn write_bin_twiddles(&self, gpu: &Gpu, t: usize, sign: f64) {
        let Filter::Ideal { bins, clip_len } = &self.spec.filter else {
            return;
        };
        let tw: Vec<[f32; 2]> = bins
            .iter()
            .map(|&j| {
                let m = (j * t) % clip_len;
                let th = sign * 2.0 * std::f64::consts::PI * m as f64 / *clip_len as f64;
                [th.cos() as f32, th.sin() as f32]
            })
            .collect();
        if self.spec.bintw_uniform {
            let padded: Vec<[f32; 4]> = tw.iter().map(|w| [w[0], w[1], 0.0, 0.0]).collect();
            gpu.write(&self.bintw, 0, &padded);
        } else {
            gpu.write(&self.bintw, 0, &tw);
        }
    }

    fn filter_buffers(&self, g: usize) -> Vec<(String, Slice<'_>)> {
        let gr = &self.groups[g];
        let mut v: Vec<(String, Slice<'_>)> = vec![
            ("ph_params".into(), (&gr.params).into()),
            ("ph_sos".into(), (&self.sos).into()),
            ("ph_bintw".into(), (&self.bintw).into()),
            ("ph_refc".into(), (&gr.refc).into()),
            ("ph_refc2".into(), (&gr.refc).into()),
            ("ph_dphi".into(), (&gr.dphi).into()),
            ("ph_dphi2".into(), (&gr.dphi).into()),
        ];
        if gr.layout == StateLayout::Interleaved {
            v.push(("ph_state".into(), (&gr.state[0]).into()));
        } else {
            for (k, s) in gr.state.iter().enumerate() {
                v.push((format!("ph_state{k}"), s.into()));
            }
            if let Some(s) = gr.state.first() {
                v.push(("ph_state".into(), s.into()));
            }
        }
        v
    }

    /// A load hook of group `g` that loads coefficient `e` of `coef` amplified by its filtered
    /// phase (the collapse's first pass): `c · exp(iα·φ̃)`, φ̃ from the filter run now
    /// (`Source::Filter`: Butterworth update or ideal synthesis) or stored.
    pub fn fused_load<'a>(
        &'a self,
        g: usize,
        source: Source,
        amp: &'a Amplify,
        a: usize,
        coef: &'a GpuBuffer,
    ) -> Hook<'a> {
        let spec = self.spec_of(g);
        let mut buffers = self.filter_buffers(g);
        buffers.push(("ph_coef".into(), coef.into()));
        buffers.push(("amp_params".into(), amp.params(a).into()));
        Hook {
            single: spec.fused_load_code(source, amp.attenuate, false),
            pair: Some(spec.fused_load_code(source, amp.attenuate, true)),
            buffers,
            traffic: fused_load_traffic(&spec, source, amp.attenuate),
        }
    }

    /// The round-trip hook of group `g`: the coefficient the build's column transform left,
    /// amplified by its filtered phase (filter run now), handed to the collapse's.
    pub fn fused_between<'a>(&'a self, g: usize, amp: &'a Amplify, a: usize) -> Hook<'a> {
        let spec = self.spec_of(g);
        let mut buffers = self.filter_buffers(g);
        buffers.push(("amp_params".into(), amp.params(a).into()));
        Hook {
            single: spec.fused_between_code(amp.attenuate),
            pair: None,
            buffers,
            traffic: fused_between_traffic(&spec, amp.attenuate),
        }
    }

    /// The ideal filter's analysis as a store hook of the build's last transform: the phase
    /// difference of every coefficient it produces, accumulated into the kept bins; with
    /// `keep`, each coefficient is also written there (the frame's slot of a coefficient cache).
    pub fn accumulate_store<'a>(
        &'a self,
        g: usize,
        keep: Option<&'a GpuBuffer>,
    ) -> Result<Hook<'a>> {
        if !matches!(self.spec.filter, Filter::Ideal { .. }) {
            return Err(Error::gpu("only the ideal filter accumulates"));
        }
        let spec = self.spec_of(g);
        let mut buffers = self.filter_buffers(g);
        let mut traffic = accumulate_store_traffic(&spec);
        if let Some(k) = keep {
            buffers.push(("ph_keep".into(), k.into()));
            buffers.push(("ph_keep4".into(), k.into()));
            traffic.per_element.written += 8;
        }
        Ok(Hook {
            single: spec.accumulate_store_code(false, keep.is_some()),
            pair: Some(spec.accumulate_store_code(true, keep.is_some())),
            buffers,
            traffic,
        })
    }

    /// Bind the standalone kernel for group `g` reading coefficients `coef`: the filter step
    /// that stores the filtered phase (Butterworth, or the ideal synthesis in `synthesis`), or
    /// the ideal accumulation.
    pub fn bind(&self, gpu: &Gpu, g: usize, coef: &GpuBuffer, op: PhaseOp) -> Result<BoundPhase> {
        if op == PhaseOp::Accumulate && !matches!(self.spec.filter, Filter::Ideal { .. }) {
            return Err(Error::gpu("only the ideal filter accumulates"));
        }
        let kernel = gpu.kernel_from(&self.spec_of(g).kernel_source(op))?;
        let mut named = self.filter_buffers(g);
        named.push(("ph_coef".into(), coef.into()));
        let refs: Vec<(&str, Slice<'_>)> = kernel_named(&kernel, &named);
        let bindings = gpu.bind_named(&kernel, &refs)?;
        let traffic = kernel_traffic(&self.spec_of(g), self.groups[g].n, op);
        Ok(BoundPhase {
            kernel,
            bindings,
            groups: self.groups[g].groups,
            traffic,
        })
    }
}

/// The subset of `named` a kernel binds (the stage offers every buffer by name).
fn kernel_named<'a>(
    kernel: &Kernel,
    named: &'a [(String, Slice<'a>)],
) -> Vec<(&'a str, Slice<'a>)> {
    named
        .iter()
        .filter(|(n, _)| kernel.binding_names().iter().any(|k| k == n))
        .map(|(n, s)| (n.as_str(), *s))
        .collect()
}

/// What the standalone phase kernel does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhaseOp {
    /// Store the filtered phase (Butterworth step, or ideal synthesis).
    Filter,
    /// Ideal analysis: accumulate the bins.
    Accumulate,
}

/// A bound standalone phase kernel.
pub struct BoundPhase {
    kernel: Arc<Kernel>,
    bindings: Bindings,
    groups: [u32; 3],
    traffic: Traffic,
}

impl BoundPhase {
    /// Record the dispatch.
    pub fn encode<'a>(&'a self, batch: &mut Batch<'a>) {
        batch.dispatch_traffic(&self.kernel, &self.bindings, self.groups, self.traffic);
    }

    /// Bytes one dispatch moves.
    pub fn traffic(&self) -> Traffic {
        self.traffic
    }
}
