//! Every kernel the library composes validates with naga and passes the binding check by
//! reflection (declared bindings are exactly the module's, each used by `main` with its
//! access), and host structs shared with WGSL have the layout naga reflects. No GPU needed.

use phasemag::fft::codegen;
use phasemag::fft::plan::Direction;
use phasemag::fft::transform::{
    BufRef, Dst, FftConfig, Pair, PassPlan, Src, StepPlan, Strided, WorkgroupPlan,
};
use phasemag::fft::wgsl::{bluestein_kernel, pass_kernel, workgroup_kernel, HookCode};
use phasemag::fft::{LoadSpec, Skip, StoreSpec, TransformPlan, TransformSpec};
use phasemag::gpu::{AdapterClass, DeviceLimits, KernelSource};
use phasemag::phase::{Filter, PhaseOp, PhaseSpec, Source, StateLayout, StatePrecision};
use phasemag::pyramid::gpu::{accumulate_code, band_load_code, FilterSource, Last};
use phasemag::shaders::{check_bindings, validate};

fn check(src: &KernelSource) {
    check_bindings(src).unwrap_or_else(|e| panic!("{e}"));
}

fn butterworth(layout: StateLayout, precision: StatePrecision) -> PhaseSpec {
    PhaseSpec {
        filter: Filter::Butterworth {
            sections: vec![[0.1, 0.0, -0.1, -1.8, 0.81], [0.1, 0.0, -0.1, -1.7, 0.8]],
        },
        precision,
        layout,
        bintw_uniform: true,
    }
}

fn ideal(bintw_uniform: bool) -> PhaseSpec {
    PhaseSpec {
        filter: Filter::Ideal {
            bins: vec![3, 4, 5],
            clip_len: 64,
        },
        precision: StatePrecision::F32,
        layout: StateLayout::Interleaved,
        bintw_uniform,
    }
}

/// Every phase spec the library can make.
fn phase_specs() -> Vec<PhaseSpec> {
    let mut v = Vec::new();
    for layout in [StateLayout::Interleaved, StateLayout::PerSection] {
        for p in [StatePrecision::F32, StatePrecision::F16] {
            v.push(butterworth(layout, p));
        }
    }
    v.push(ideal(true));
    v.push(ideal(false));
    v
}

/// Load hooks: the band load and every phase load, both forms.
fn loads(pair: bool) -> Vec<HookCode> {
    let mut v = vec![
        band_load_code(pair, FilterSource::Stored),
        band_load_code(pair, FilterSource::Computed),
    ];
    for spec in phase_specs() {
        for source in [Source::Filter, Source::Stored] {
            for attenuate in [false, true] {
                v.push(spec.fused_load_code(source, attenuate, pair));
            }
        }
    }
    v
}

fn stores(pair: bool) -> Vec<HookCode> {
    let mut v = Vec::new();
    for keep in [false, true] {
        v.push(ideal(true).accumulate_store_code(pair, keep));
        v.push(ideal(false).accumulate_store_code(pair, keep));
    }
    v
}

fn reduces(pair: bool) -> Vec<HookCode> {
    let mut v = Vec::new();
    for src in [FilterSource::Stored, FilterSource::Computed] {
        if pair {
            v.push(accumulate_code(Last::Columns, true, src));
        } else {
            v.push(accumulate_code(Last::Columns, false, src));
            v.push(accumulate_code(Last::Rows, false, src));
        }
    }
    v
}

fn betweens() -> Vec<HookCode> {
    let mut v = Vec::new();
    for spec in phase_specs() {
        for attenuate in [false, true] {
            v.push(spec.fused_between_code(attenuate));
        }
    }
    v
}

#[allow(clippy::too_many_arguments)]
fn pass(
    radix: usize,
    ns: usize,
    dir: Direction,
    jfast: bool,
    pair: Pair,
    uniform_twiddles: bool,
    live_len: u32,
    src: Src,
    dst: Dst,
) -> PassPlan {
    let n = radix * 4;
    let layout = if jfast {
        Strided::image_rows(6, n, 4)
    } else {
        Strided::columns(n, 6, 4, 0)
    };
    PassPlan {
        n,
        radix,
        ns,
        dir,
        tw_offset: 0,
        src,
        dst,
        jfast,
        pair,
        j_group: !jfast && uniform_twiddles,
        one_group: false,
        fast_div: true,
        uniform_twiddles,
        layout,
        transforms: layout.batch,
        live: None,
        live_len,
        scale: 1.0,
        groups: [1, 1, 1],
        grid_x: 1,
    }
}

/// Every generated radix, both directions, contiguous and strided, plain, paired and with
/// uniform twiddles and live lists; and the hooks in every form a pass calls them.
#[test]
fn pass_kernels_check() {
    let buf = |b| Src::Buffer(b);
    let out = Dst::Buffer(BufRef::Output);
    for dir in [Direction::Forward, Direction::Inverse] {
        for radix in (1usize..=64).filter(|&r| codegen::supported(r)) {
            for jfast in [true, false] {
                let pairs: &[Pair] = if jfast {
                    &[Pair::None, Pair::Butterflies]
                } else {
                    &[Pair::None, Pair::Columns]
                };
                for &pair in pairs {
                    for (ns, uniform) in [(1, false), (4, false), (4, true)] {
                        if pair == Pair::Butterflies && !(ns % 2 == 0 || radix % 2 == 0) {
                            continue;
                        }
                        for live in [0, 16] {
                            let p = pass(
                                radix,
                                ns,
                                dir,
                                jfast,
                                pair,
                                uniform,
                                live,
                                buf(BufRef::Input),
                                out,
                            );
                            check(&pass_kernel(&p, None, None));
                        }
                    }
                }
            }
        }
        // Hooks, at a few radices (the hook code is the same at every radix).
        for radix in [2usize, 6, 25, 64] {
            for jfast in [true, false] {
                let pairs: Vec<Pair> = if jfast {
                    vec![Pair::None, Pair::Butterflies]
                } else {
                    vec![Pair::None, Pair::Columns]
                };
                for pair in pairs {
                    let two = pair != Pair::None;
                    for ns in [1usize, 4] {
                        for h in loads(two) {
                            let p = pass(radix, ns, dir, jfast, pair, true, 0, Src::Hook, out);
                            check(&pass_kernel(&p, Some(&h), None));
                        }
                        for h in stores(two) {
                            let p = pass(
                                radix,
                                ns,
                                dir,
                                jfast,
                                pair,
                                true,
                                0,
                                buf(BufRef::Scratch),
                                Dst::Hook,
                            );
                            check(&pass_kernel(&p, None, Some(&h)));
                        }
                        if pair != Pair::Butterflies {
                            for h in reduces(two) {
                                for live in [0, 16] {
                                    let p = pass(
                                        radix,
                                        ns,
                                        dir,
                                        jfast,
                                        pair,
                                        true,
                                        live,
                                        buf(BufRef::Scratch),
                                        Dst::Reduce,
                                    );
                                    check(&pass_kernel(&p, None, Some(&h)));
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Workgroup-memory transforms: plain, with load and store hooks, the round trip, the
/// reducing store, live lists; and Bluestein's steps with hooks.
#[test]
fn workgroup_and_bluestein_kernels_check() {
    let limits = DeviceLimits::gpu_profile();
    let cfg = FftConfig::for_class(AdapterClass::Gpu);
    for n in [2usize, 12, 360, 1000, 1024] {
        for (layout, rows) in [
            (Strided::image_rows(6, n, 3), true),
            (Strided::columns(n, 6, 3, 0), false),
        ] {
            let live = [true, false].repeat(layout.batch / 2 + 1)[..layout.batch].to_vec();
            let specs = vec![
                TransformSpec::plain(layout, Direction::Forward),
                TransformSpec {
                    load: LoadSpec::Hook { pair: false },
                    in_place: false,
                    skip: Skip::InputZero(live.clone()),
                    ..TransformSpec::plain(layout, Direction::Inverse)
                },
                TransformSpec {
                    store: StoreSpec::Hook { pair: false },
                    in_place: false,
                    ..TransformSpec::plain(layout, Direction::Inverse)
                },
                TransformSpec {
                    round_trip: true,
                    in_place: false,
                    ..TransformSpec::plain(layout, Direction::Inverse)
                },
                TransformSpec {
                    store: StoreSpec::Reduce { pair: false },
                    in_place: false,
                    skip: Skip::OutputUnused(live.clone()),
                    ..TransformSpec::plain(layout, Direction::Forward)
                },
            ];
            for spec in specs {
                let plan = TransformPlan::new(spec.clone(), &cfg, &limits).unwrap();
                for s in &plan.steps {
                    let StepPlan::Workgroup(w) = s else {
                        panic!("n={n}: not a workgroup kernel: {s:?}");
                    };
                    check_wg(w, rows);
                }
            }
        }
    }
    // Bluestein (97) with a load and a store hook.
    for (load, store) in [(true, false), (false, true), (false, false)] {
        let layout = Strided::image_rows(4, 97, 2);
        let spec = TransformSpec {
            load: if load {
                LoadSpec::Hook { pair: false }
            } else {
                LoadSpec::Data
            },
            store: if store {
                StoreSpec::Hook { pair: false }
            } else {
                StoreSpec::Data
            },
            in_place: !load && !store,
            ..TransformSpec::plain(layout, Direction::Forward)
        };
        for cfg in [
            FftConfig::for_class(AdapterClass::Gpu),
            FftConfig::for_class(AdapterClass::Cpu),
        ] {
            let plan = TransformPlan::new(spec.clone(), &cfg, &limits).unwrap();
            for s in &plan.steps {
                match s {
                    StepPlan::Bluestein(c) => {
                        let l = loads(false).remove(1);
                        let st = stores(false).remove(0);
                        check(&bluestein_kernel(
                            c,
                            load.then_some(&l),
                            store.then_some(&st),
                        ));
                    }
                    StepPlan::Workgroup(w) => check(&workgroup_kernel(w, None, None, None)),
                    StepPlan::Pass(p) => check(&pass_kernel(p, None, None)),
                }
            }
        }
    }
}

fn check_wg(w: &WorkgroupPlan, rows: bool) {
    let l = (w.src == Src::Hook).then(|| {
        if rows {
            // Workgroup transforms run on GPUs, whose plan computes the gains.
            band_load_code(false, FilterSource::Computed)
        } else {
            butterworth(StateLayout::Interleaved, StatePrecision::F32).fused_load_code(
                Source::Filter,
                false,
                false,
            )
        }
    });
    let b = w.round_trip.then(|| betweens().remove(0));
    let st = match w.dst {
        Dst::Hook => Some(stores(false).remove(0)),
        Dst::Reduce => Some(accumulate_code(Last::Rows, false, FilterSource::Computed)),
        _ => None,
    };
    check(&workgroup_kernel(w, l.as_ref(), b.as_ref(), st.as_ref()));
    if w.round_trip {
        for h in betweens() {
            check(&workgroup_kernel(w, l.as_ref(), Some(&h), st.as_ref()));
        }
    }
}

/// The phase stage's own kernels, the blur, the frame steps and the standalone accumulate.
#[test]
fn element_kernels_check() {
    for spec in phase_specs() {
        check(&spec.kernel_source(PhaseOp::Filter));
        if matches!(spec.filter, Filter::Ideal { .. }) {
            check(&spec.kernel_source(PhaseOp::Accumulate));
        }
    }
    for horizontal in [true, false] {
        check(&phasemag::phase::blur::kernel_source(6, 4, horizontal));
    }
    for step in ["load", "residual", "clear", "store"] {
        check(&phasemag::pyramid::gpu::frame_kernel_source(step));
    }
    check(&phasemag::pyramid::gpu::accumulate_kernel_source());
    check(&phasemag::track::phase::kernel_source());
    for warped in [false, true] {
        check(&phasemag::field::kernel_source(
            warped,
            phasemag::field::LANCZOS_LOBES,
        ));
        check(&phasemag::field::kernel_source(
            warped,
            phasemag::field::PREDICTOR_LOBES,
        ));
    }
    check(&phasemag::field::slopes_kernel_source());
}

/// A binding a kernel declares but does not use, one it uses under another name, and a
/// read-write binding never written are refused.
#[test]
fn binding_check_refuses_miswired_kernels() {
    use phasemag::gpu::{Access, BindingDecl};
    let main = |stmt: &str| format!("@compute @workgroup_size(1)\nfn main() {{\n    {stmt}\n}}\n");
    let ok = KernelSource {
        label: "ok".into(),
        body: main("a[0] = b[0];"),
        bindings: vec![
            BindingDecl::new("a", "array<f32>", Access::ReadWrite),
            BindingDecl::new("b", "array<f32>", Access::Read),
        ],
    };
    check(&ok);
    let unused = KernelSource {
        body: main("a[0] = 1.0;"),
        ..ok.clone()
    };
    let e = check_bindings(&unused).unwrap_err();
    assert!(e.contains("does not read binding b"), "{e}");
    let unwritten = KernelSource {
        body: main("let x = a[0] + b[0];"),
        ..ok.clone()
    };
    let e = check_bindings(&unwritten).unwrap_err();
    assert!(e.contains("does not write binding a"), "{e}");
    let broken = KernelSource {
        body: main("a[0] = c[0];"),
        ..ok
    };
    assert!(check_bindings(&broken).unwrap_err().contains("ok"));
}

#[test]
fn broken_shader_reports_readably() {
    let e = validate("broken", "fn main() { let x: u32 = 1.5; }").unwrap_err();
    assert!(e.contains("broken"), "{e}");
}

/// Byte offsets and size of a WGSL struct as naga lays it out.
fn wgsl_layout(src: &str, name: &str) -> (Vec<(String, u32)>, u32) {
    let module = naga::front::wgsl::parse_str(src).unwrap_or_else(|e| panic!("{name}: {e}"));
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

/// The one helper: a host struct and its WGSL twin (in `src`) have the same size and members
/// at the same offsets, in order.
macro_rules! layout_matches {
    ($ty:ty, $src:expr, [$($field:ident),* $(,)?]) => {{
        let name = stringify!($ty).rsplit("::").next().unwrap();
        let (members, size) = wgsl_layout(&$src, name);
        let host: Vec<(&str, usize)> = vec![$((stringify!($field), std::mem::offset_of!($ty, $field))),*];
        assert_eq!(size as usize, std::mem::size_of::<$ty>(), "{name} size");
        assert_eq!(members.len(), host.len(), "{name} members");
        for ((wname, woff), (hname, hoff)) in members.iter().zip(&host) {
            assert_eq!(wname, hname, "{name}");
            assert_eq!(*woff as usize, *hoff, "{name}.{wname}");
        }
    }};
}

#[test]
fn host_structs_match_wgsl() {
    use phasemag::fft::FftLayout;
    use phasemag::phase::amplify::AmpParams;
    use phasemag::phase::blur::BlurParams;
    use phasemag::phase::PhaseParams;
    use phasemag::pyramid::gpu::{BandParams, FrameParams};
    use phasemag::shaders as sh;
    use phasemag::track::phase::TrackParams;
    layout_matches!(
        FftLayout,
        sh::FFT_PARAMS,
        [batch, es, bg, bs0, bs1, offset, grid_x, tw_off, scale, m, inv_batch, inv_bg]
    );
    layout_matches!(
        BandParams,
        sh::BAND_INDEX,
        [full_h, full_w, hb, wb, k, grid_x, inv_hb, off_r, off_c, pad1]
    );
    layout_matches!(
        FrameParams,
        sh::FRAME,
        [n, grid_x, full_w, inner_h, inner_w, top, left, pad_mode]
    );
    layout_matches!(
        PhaseParams,
        format!("{}{}", sh::COMPLEX, sh::PHASE_DIFF),
        [n, grid_x, pad0, scale]
    );
    layout_matches!(
        AmpParams,
        format!(
            "const ATTENUATE: bool = false;\n{}{}",
            sh::COMPLEX,
            sh::AMPLIFY
        ),
        [alpha, pad0, pad1, pad2]
    );
    layout_matches!(
        phasemag::pyramid::gpu::GainParams,
        format!(
            "{}{}@group(0) @binding(0) var<uniform> pyr_gain: GainParams;\n",
            sh::BAND_INDEX,
            sh::BAND_GAIN
        ),
        [
            windowed,
            power,
            edge_y,
            edge_x,
            half_h,
            half_w,
            sqrt_c,
            log2_outer,
            log2_inner,
            t,
            half_pi_over_t,
            ht,
            rho_scale,
            shift,
            sqrt_c6,
            pad0,
            orient
        ]
    );
    layout_matches!(
        BlurParams,
        phasemag::phase::blur::kernel_source(3, 3, true).wgsl(),
        [hb, wb, k, grid_x]
    );
    layout_matches!(
        TrackParams,
        phasemag::track::phase::kernel_source().wgsl(),
        [hb, wb, r0, r1, c0, c1, sx, sy, dx, dy, pad0, pad1]
    );
    layout_matches!(
        phasemag::field::FieldParams,
        phasemag::field::kernel_source(false, 1).wgsl(),
        [hb, wb, count, npts, sx, sy, rx, ry]
    );
    layout_matches!(
        phasemag::lagrangian::WarpParams,
        phasemag::lagrangian::warp_kernel_source().wgsl(),
        [width, height, gw, gh, x0, y0, inv_step, alpha, iterations, planes, grid_x, pad0]
    );
    use phasemag::denoise::DenoiseParams;
    layout_matches!(
        DenoiseParams,
        format!(
            "const WG: u32 = 256u;\n{}",
            phasemag::denoise::DENOISE_PARAMS
        ),
        [
            height,
            width,
            win_rows,
            win_cols,
            estimate_noise,
            noise,
            lambda,
            offset,
            count,
            chunk,
            pad0,
            pad1
        ]
    );
}
