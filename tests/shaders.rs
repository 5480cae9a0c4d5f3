//! Every shader family validates with naga (with representative constants), and host structs
//! shared with WGSL have the same layout as naga reflects.

use phasemag::fft::gpu::{
    bluestein_source, pass_source, pass_source_io, wg_source, PassIo, PassShape,
};
use phasemag::fft::plan::{factorize, Stockham};
use phasemag::fft::{Direction, FftLayout};
use phasemag::shaders::validate;

#[test]
fn fft_shaders_validate() {
    for dir in [Direction::Forward, Direction::Inverse] {
        // Every radix the butterfly generator emits (composite ones up to 64).
        for radix in (1usize..=64).filter(|&r| phasemag::fft::codegen::supported(r)) {
            for jfast in [true, false] {
                let src = pass_source(radix * 4, radix, 4, dir, jfast);
                validate(&format!("fft_pass r={radix}"), &src).unwrap_or_else(|e| panic!("{e}"));
                for (uniform_twiddles, pair) in [(false, false), (true, false), (true, true)] {
                    let shape = PassShape {
                        one_group: true,
                        fast_div: true,
                        uniform_twiddles,
                        pair,
                        j_group: !jfast && pair,
                        ..PassShape::default()
                    };
                    let src = pass_source_io(radix * 4, radix, 4, dir, jfast, PassIo::Plain, shape);
                    validate(&format!("fft_pass r={radix} {shape:?}"), &src)
                        .unwrap_or_else(|e| panic!("{e}"));
                }
            }
            // Band I/O fused into the first (load, rows) and last (accumulate, columns) pass.
            let mut ios = vec![
                (PassIo::BandLoad, true),
                (PassIo::BandAccumulate, false),
                (PassIo::Plain, false),
            ];
            for attenuate in [false, true] {
                ios.push((PassIo::AmplifyLoad { attenuate }, true));
                for f16_state in [false, true] {
                    ios.push((
                        PassIo::PhaseAmplifyLoad {
                            attenuate,
                            nsec: 2,
                            f16_state,
                        },
                        true,
                    ));
                }
            }
            for (io, jfast) in ios {
                for (ns, one_group, fast_div) in
                    [(1usize, false, false), (4, true, true), (4, false, true)]
                {
                    // Paired butterflies (first passes need an even radix) where allowed.
                    let pairs: &[bool] =
                        if (jfast && (ns > 1 || radix % 2 == 0)) || io == PassIo::BandAccumulate {
                            &[false, true]
                        } else {
                            &[false]
                        };
                    // Live-transform lists (support skipping) where the engine uses them.
                    let lives: &[u32] = match io {
                        PassIo::Plain | PassIo::BandLoad | PassIo::BandAccumulate => &[0, 16],
                        _ => &[0],
                    };
                    for (&pair, &live_len) in
                        pairs.iter().flat_map(|p| lives.iter().map(move |l| (p, l)))
                    {
                        let shape = PassShape {
                            one_group,
                            fast_div,
                            uniform_twiddles: ns > 1,
                            pair,
                            j_group: !jfast && one_group,
                            live_len,
                            live_binding: match (io, pair) {
                                (PassIo::Plain, _) => 4,
                                (PassIo::BandLoad, true) => 7,
                                _ => 6,
                            },
                        };
                        let src = pass_source_io(radix * 4, radix, ns, dir, jfast, io, shape);
                        validate(&format!("fft_pass r={radix} {io:?} {shape:?}"), &src)
                            .unwrap_or_else(|e| panic!("{e}"));
                        if live_len > 0 {
                            assert!(src.contains("live_at("), "{io:?}: live list unused");
                        }
                    }
                }
            }
        }
        for n in [2usize, 12, 360, 1024] {
            let plan = Stockham::new(&factorize(n).unwrap());
            for lane_t in [true, false] {
                let src = wg_source(&plan, 2, 64, dir, lane_t);
                validate(&format!("fft_wg n={n}"), &src).unwrap_or_else(|e| panic!("{e}"));
            }
        }
    }
    for mode in 0..3 {
        validate("fft_bluestein", &bluestein_source(97, mode)).unwrap_or_else(|e| panic!("{e}"));
    }
}

/// The pyramid, phase, amplify, blur and phase-tracking kernels, composed as the library
/// composes them (constants and snippets).
#[test]
fn element_shaders_validate() {
    use phasemag::shaders::{self as sh, compose, Const};
    let check = |label: &str, consts: &[Const], parts: &[&str]| {
        validate(label, &compose(consts, parts)).unwrap_or_else(|e| panic!("{e}"));
    };
    for mode in 0..4u32 {
        let c = [Const::U32("MODE", mode), Const::U32("WG_X", 64)];
        check("frame", &c, &[sh::COMPLEX, sh::FRAME]);
        if mode < 2 {
            check("band", &c, &[sh::COMPLEX, sh::BAND_INDEX, sh::BAND]);
        }
    }
    for state in [sh::STATE_F32, sh::STATE_F16] {
        for bintw in [sh::BINTW_UNIFORM, sh::BINTW_STORAGE] {
            for mode in 0..3u32 {
                let c = [
                    Const::U32("MODE", mode),
                    Const::U32("NSEC", 2),
                    Const::U32("NBINS", 3),
                    Const::U32("NBINS_U", 3),
                    Const::U32("WG_X", 64),
                ];
                check(
                    "phase",
                    &c,
                    &[sh::COMPLEX, state, bintw, sh::PHASE_FN, sh::PHASE],
                );
            }
        }
    }
    for attenuate in [false, true] {
        let c = [Const::Bool("ATTENUATE", attenuate), Const::U32("WG_X", 64)];
        check("amplify", &c, &[sh::COMPLEX, sh::AMPLIFY_FN, sh::AMPLIFY]);
    }
    for mode in 0..2u32 {
        let c = [
            Const::U32("MODE", mode),
            Const::U32("RADIUS", 6),
            Const::U32("WQ", 4),
            Const::U32("OUT", 8),
            Const::U32("WG_X", 64),
        ];
        check("blur", &c, &[sh::COMPLEX, sh::BLUR]);
    }
    check(
        "phase track",
        &[Const::U32("WG", 64)],
        &[sh::COMPLEX, sh::PHASE_TRACK],
    );
}

#[test]
fn broken_shader_reports_readably() {
    let e = validate("broken", "fn main() { let x: u32 = 1.5; }").unwrap_err();
    assert!(e.contains("broken"), "{e}");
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

/// The WGSL struct `name` in `src` has the host struct's size and its members at the host's
/// offsets, in order.
fn assert_layout(src: &str, name: &str, host_size: usize, host: &[(&str, usize)]) {
    let (members, size) = wgsl_layout(src, name);
    assert_eq!(size as usize, host_size, "{name} size");
    assert_eq!(members.len(), host.len(), "{name} members");
    for ((wname, woff), (hname, hoff)) in members.iter().zip(host) {
        assert_eq!(wname, hname);
        assert_eq!(*woff as usize, *hoff, "{name}.{wname}");
    }
}

#[test]
fn fft_layout_matches_wgsl() {
    use std::mem::offset_of;
    let src = pass_source(8, 8, 1, Direction::Forward, true);
    assert_layout(
        &src,
        "FftLayout",
        std::mem::size_of::<FftLayout>(),
        &[
            ("batch", offset_of!(FftLayout, batch)),
            ("es", offset_of!(FftLayout, es)),
            ("bg", offset_of!(FftLayout, bg)),
            ("bs0", offset_of!(FftLayout, bs0)),
            ("bs1", offset_of!(FftLayout, bs1)),
            ("offset", offset_of!(FftLayout, offset)),
            ("grid_x", offset_of!(FftLayout, grid_x)),
            ("tw_off", offset_of!(FftLayout, tw_off)),
            ("scale", offset_of!(FftLayout, scale)),
            ("m", offset_of!(FftLayout, m)),
            ("inv_batch", offset_of!(FftLayout, inv_batch)),
            ("inv_bg", offset_of!(FftLayout, inv_bg)),
        ],
    );
}

#[test]
fn band_params_match_wgsl() {
    use phasemag::pyramid::gpu::BandParams;
    use phasemag::shaders::{self as sh, compose, Const};
    use std::mem::offset_of;
    let src = compose(
        &[Const::U32("MODE", 0), Const::U32("WG_X", 64)],
        &[sh::COMPLEX, sh::BAND_INDEX, sh::BAND],
    );
    assert_layout(
        &src,
        "BandParams",
        std::mem::size_of::<BandParams>(),
        &[
            ("full_h", offset_of!(BandParams, full_h)),
            ("full_w", offset_of!(BandParams, full_w)),
            ("hb", offset_of!(BandParams, hb)),
            ("wb", offset_of!(BandParams, wb)),
            ("k", offset_of!(BandParams, k)),
            ("grid_x", offset_of!(BandParams, grid_x)),
            ("inv_hb", offset_of!(BandParams, inv_hb)),
            ("pad1", offset_of!(BandParams, pad1)),
        ],
    );
}
