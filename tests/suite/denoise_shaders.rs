//! The denoising shaders validate with naga, and `DenoiseParams` has the layout naga reflects
//! for the WGSL struct. No GPU needed.

use phasemag::denoise::{
    reduce_source, tvd_source, wiener_source, DenoiseParams, TvdPass, WienerPass,
};
use phasemag::shaders::validate;

#[test]
fn denoise_shaders_validate() {
    for pass in [WienerPass::Rows, WienerPass::Columns, WienerPass::Apply] {
        validate(&format!("wiener {pass:?}"), &wiener_source(pass))
            .unwrap_or_else(|e| panic!("{e}"));
    }
    for pass in [
        TvdPass::Init,
        TvdPass::Step,
        TvdPass::Momentum,
        TvdPass::Update,
        TvdPass::Energy,
        TvdPass::Div,
    ] {
        validate(&format!("tvd {pass:?}"), &tvd_source(pass)).unwrap_or_else(|e| panic!("{e}"));
    }
    validate("denoise reduce", &reduce_source()).unwrap_or_else(|e| panic!("{e}"));
}

/// Byte offsets and size of a WGSL struct as naga lays it out.
fn wgsl_layout(src: &str, name: &str) -> (Vec<(String, u32)>, u32) {
    let module = validate(name, src).unwrap();
    let mut layouter = naga::proc::Layouter::default();
    layouter.update(module.to_ctx()).unwrap();
    for (handle, ty) in module.types.iter() {
        if ty.name.as_deref() == Some(name) {
            if let naga::TypeInner::Struct { members, .. } = &ty.inner {
                let m = members
                    .iter()
                    .map(|m| (m.name.clone().unwrap_or_default(), m.offset))
                    .collect();
                return (m, layouter[handle].size);
            }
        }
    }
    panic!("struct {name} not found");
}

#[test]
fn denoise_params_layout_matches_wgsl() {
    let (members, size) = wgsl_layout(&reduce_source(), "DenoiseParams");
    assert_eq!(size as usize, std::mem::size_of::<DenoiseParams>());
    let p = DenoiseParams::default();
    let base = &p as *const _ as usize;
    let host = [
        ("height", &p.height as *const _ as usize),
        ("width", &p.width as *const _ as usize),
        ("win_rows", &p.win_rows as *const _ as usize),
        ("win_cols", &p.win_cols as *const _ as usize),
        ("estimate_noise", &p.estimate_noise as *const _ as usize),
        ("noise", &p.noise as *const _ as usize),
        ("lambda", &p.lambda as *const _ as usize),
        ("offset", &p.offset as *const _ as usize),
        ("count", &p.count as *const _ as usize),
        ("chunk", &p.chunk as *const _ as usize),
        ("pad0", &p.pad0 as *const _ as usize),
        ("pad1", &p.pad1 as *const _ as usize),
    ];
    assert_eq!(members.len(), host.len());
    for ((wname, woff), (hname, hptr)) in members.iter().zip(host) {
        assert_eq!(wname, hname);
        assert_eq!(*woff as usize, hptr - base, "member {wname}");
    }
}
