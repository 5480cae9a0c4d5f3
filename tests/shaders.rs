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
                let shape = PassShape {
                    one_group: true,
                    fast_div: true,
                };
                let src = pass_source_io(radix * 4, radix, 4, dir, jfast, PassIo::Plain, shape);
                validate(&format!("fft_pass r={radix} {shape:?}"), &src)
                    .unwrap_or_else(|e| panic!("{e}"));
            }
            // Band I/O fused into the first (load, rows) and last (accumulate, columns) pass.
            for (io, jfast) in [
                (PassIo::BandLoad, true),
                (PassIo::BandAccumulate, false),
                (PassIo::AmplifyLoad { attenuate: false }, true),
                (PassIo::AmplifyLoad { attenuate: true }, true),
            ] {
                for (ns, fast) in [(1usize, false), (4, true)] {
                    let shape = PassShape {
                        one_group: fast,
                        fast_div: fast,
                    };
                    let src = pass_source_io(radix * 4, radix, ns, dir, jfast, io, shape);
                    validate(&format!("fft_pass r={radix} {io:?}"), &src)
                        .unwrap_or_else(|e| panic!("{e}"));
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

#[test]
fn fft_layout_matches_wgsl() {
    let src = pass_source(8, 8, 1, Direction::Forward, true);
    let (members, size) = wgsl_layout(&src, "FftLayout");
    assert_eq!(size as usize, std::mem::size_of::<FftLayout>());
    let l = FftLayout::default();
    let base = &l as *const _ as usize;
    let host = [
        ("batch", &l.batch as *const _ as usize),
        ("es", &l.es as *const _ as usize),
        ("bg", &l.bg as *const _ as usize),
        ("bs0", &l.bs0 as *const _ as usize),
        ("bs1", &l.bs1 as *const _ as usize),
        ("offset", &l.offset as *const _ as usize),
        ("grid_x", &l.grid_x as *const _ as usize),
        ("tw_off", &l.tw_off as *const _ as usize),
        ("scale", &l.scale as *const _ as usize),
        ("m", &l.m as *const _ as usize),
        ("inv_batch", &l.inv_batch as *const _ as usize),
        ("inv_bg", &l.inv_bg as *const _ as usize),
    ];
    assert_eq!(members.len(), host.len());
    for ((wname, woff), (hname, hptr)) in members.iter().zip(host) {
        assert_eq!(wname, hname);
        assert_eq!(*woff as usize, hptr - base, "member {wname}");
    }
}
