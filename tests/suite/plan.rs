//! The magnification plan: its traffic and dispatch model (no GPU), and the model against what
//! a magnifier records when it encodes one frame (GPU).

use phasemag::fft::{Execution, FftConfig, FftEngine};
use phasemag::gpu::{AdapterClass, DeviceLimits};
use phasemag::magnify::{
    Dataflow, EngineConfig, Magnifier, MagnifyParams, MagnifyPlan, StatePrecision, Temporal,
};
use phasemag::pyramid::gpu::FilterSource;
use phasemag::pyramid::{Crops, Depth, Pyramid, PyramidSpec};

fn params(temporal: Temporal) -> MagnifyParams {
    let mut p = MagnifyParams::new(10.0, (4.0, 6.0), 125.0);
    p.pyramid = PyramidSpec {
        depth: Depth::Auto,
        ..PyramidSpec::new(Pyramid::HalfOctave)
    };
    p.temporal = temporal;
    p
}

const BW2: Temporal = Temporal::Butterworth { order: 2 };

fn plan(
    h: usize,
    w: usize,
    p: &MagnifyParams,
    limits: &DeviceLimits,
    config: &EngineConfig,
) -> MagnifyPlan {
    MagnifyPlan::new(h, w, p, 125, limits, config).unwrap()
}

fn gb(b: u64) -> f64 {
    b as f64 / 1e9
}

/// The acceptance figures: at 1024², half-octave, K = 8, Butterworth order 2, depth auto, f32
/// state, the GPU plan moves ≤ 1.8 GB in ≤ 100 dispatches per frame. Printed beside it: the
/// separate-dispatch dataflow counted the same way (what GPUs ran before the round trip), f16
/// state, the same for 1000×500, and the CPU plans.
#[test]
fn gpu_plan_meets_the_traffic_target() {
    let gpu = DeviceLimits::gpu_profile();
    let cpu = DeviceLimits::cpu_profile();
    let sep = EngineConfig {
        dataflow: Some(Dataflow::Separate),
        ..Default::default()
    };
    let stored = EngineConfig {
        filters: Some(FilterSource::Stored),
        ..Default::default()
    };
    let symmetric = EngineConfig {
        crops: Some(Crops::Symmetric),
        ..Default::default()
    };
    let p = params(BW2);
    let mut f16 = p.clone();
    f16.state_precision = StatePrecision::F16;
    for (h, w) in [(1024usize, 1024usize), (500, 1000)] {
        let rows = [
            (
                "GPU round trip",
                plan(h, w, &p, &gpu, &EngineConfig::default()),
            ),
            (
                "GPU round trip, f16 state",
                plan(h, w, &f16, &gpu, &EngineConfig::default()),
            ),
            ("GPU separate dispatches", plan(h, w, &p, &gpu, &sep)),
            (
                "GPU round trip, stored filters",
                plan(h, w, &p, &gpu, &stored),
            ),
            (
                "GPU round trip, f16 state, stored filters",
                plan(h, w, &f16, &gpu, &stored),
            ),
            (
                "CPU fused passes",
                plan(h, w, &p, &cpu, &EngineConfig::default()),
            ),
            (
                "CPU fused passes, f16 state",
                plan(h, w, &f16, &cpu, &EngineConfig::default()),
            ),
            ("CPU separate dispatches", plan(h, w, &p, &cpu, &sep)),
            (
                "GPU round trip, symmetric crops",
                plan(h, w, &p, &gpu, &symmetric),
            ),
            (
                "GPU round trip, f16 state, symmetric crops",
                plan(h, w, &f16, &gpu, &symmetric),
            ),
        ];
        let coefs: usize = rows[0]
            .1
            .groups
            .iter()
            .map(|g| g.shape.coefficients())
            .sum();
        for (name, pl) in &rows {
            eprintln!(
                "{w}×{h} {name}: {:.3} GB/frame ({:.1} B per coefficient), {} dispatches",
                gb(pl.model.bytes_per_frame),
                pl.model.bytes_per_frame as f64 / coefs as f64,
                pl.model.dispatches_per_frame
            );
            for s in &pl.model.stages {
                eprintln!(
                    "    {:22} {:8.3} GB {:4} dispatches",
                    s.stage,
                    gb(s.traffic.total()),
                    s.dispatches
                );
            }
        }
        if (h, w) == (1024, 1024) {
            let m = &rows[0].1.model;
            assert!(gb(m.bytes_per_frame) <= 1.8, "{} GB", gb(m.bytes_per_frame));
            assert!(
                m.dispatches_per_frame <= 100,
                "{} dispatches",
                m.dispatches_per_frame
            );
            assert!(rows[0]
                .1
                .groups
                .iter()
                .all(|g| g.dataflow == Dataflow::RoundTrip));
            // The round trip moves less than the separate dispatches, f16 less than f32, and
            // computing the filters' gains less than reading them (the GPU plan's default).
            assert!(m.bytes_per_frame < rows[2].1.model.bytes_per_frame);
            assert!(rows[1].1.model.bytes_per_frame < m.bytes_per_frame);
            assert_eq!(rows[0].1.filters, FilterSource::Computed);
            assert_eq!(rows[6].1.filters, FilterSource::Stored);
            assert!(m.bytes_per_frame < rows[3].1.model.bytes_per_frame);
            assert!(rows[1].1.model.bytes_per_frame < rows[4].1.model.bytes_per_frame);
            // One-sided crops (the default) move less than symmetric ones, and with f16 state
            // meet the 1.1 GB aim.
            assert!(rows[0].1.one_sided_levels > 0 && rows[8].1.one_sided_levels == 0);
            assert!(m.bytes_per_frame < rows[8].1.model.bytes_per_frame);
            assert!(rows[1].1.model.bytes_per_frame < rows[9].1.model.bytes_per_frame);
            let aim = gb(rows[1].1.model.bytes_per_frame);
            assert!(aim <= 1.1, "f16 state, one-sided crops: {aim} GB");
            assert!(rows[1].1.model.dispatches_per_frame <= 100);
        }
    }
}

/// Every binding of the plan stays within the device's limit by slicing band groups: 1080p,
/// 4K and 4096² on lavapipe's 128 MiB.
#[test]
fn large_frames_fit_the_binding_limit() {
    let cpu = DeviceLimits::cpu_profile();
    for (h, w) in [(1080usize, 1920usize), (2160, 3840), (4096, 4096)] {
        let pl = plan(h, w, &params(BW2), &cpu, &EngineConfig::default());
        let slices = pl.groups.len();
        eprintln!(
            "{w}×{h}: {slices} band groups, largest binding {:.1} MiB, {:.2} GB/frame, {} dispatches, {:.2} GiB of device memory",
            pl.largest_binding() as f64 / 1048576.0,
            gb(pl.model.bytes_per_frame),
            pl.model.dispatches_per_frame,
            pl.memory.total as f64 / (1u64 << 30) as f64
        );
        assert!(pl.largest_binding() <= cpu.max_storage_binding);
    }
}

/// A Bluestein frame size is padded to the next 7-smooth size (reflect), and the padded plan
/// models less traffic than the unpadded one.
#[test]
fn bluestein_sizes_are_padded_when_cheaper() {
    let cpu = DeviceLimits::cpu_profile();
    let padded = plan(250, 334, &params(BW2), &cpu, &EngineConfig::default());
    assert!(padded.fast_padding);
    assert_eq!(
        (padded.pad.padded_height, padded.pad.padded_width),
        (250, 336)
    );
    let raw = plan(
        250,
        334,
        &params(BW2),
        &cpu,
        &EngineConfig {
            no_fast_padding: true,
            ..Default::default()
        },
    );
    assert!(!raw.fast_padding);
    eprintln!(
        "334×250: padded to 336×250 {:.3} GB/frame, Bluestein {:.3} GB/frame",
        gb(padded.model.bytes_per_frame),
        gb(raw.model.bytes_per_frame)
    );
    assert!(padded.model.bytes_per_frame < raw.model.bytes_per_frame);
}

/// What a magnifier records when it encodes one frame (dispatches and bytes per stage) is what
/// its plan's model says, for every dataflow: the CPU's fused passes, the GPU's round trip
/// (workgroup transforms), separate dispatches with two α and the blur, the ideal filter's
/// synthesis and analysis, a Bluestein size, f16 state.
#[test]
fn model_equals_encoded_frame() {
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let cpu = FftEngine::with_config(FftConfig::for_class(AdapterClass::Cpu));
    let wg = FftEngine::with_config(FftConfig::for_class(AdapterClass::Gpu));
    // As on GPUs: the round trip, the filters' gains computed in the kernel.
    let rt = EngineConfig {
        dataflow: Some(Dataflow::RoundTrip),
        filters: Some(FilterSource::Computed),
        ..Default::default()
    };
    let rt_stored = EngineConfig {
        filters: Some(FilterSource::Stored),
        ..rt
    };
    let raw = EngineConfig {
        no_fast_padding: true,
        ..Default::default()
    };
    let mut two = params(BW2);
    two.alphas = vec![2.0, 8.0];
    two.sigma = 1.5;
    let mut half = params(BW2);
    half.state_precision = StatePrecision::F16;
    type Case<'a> = (
        &'a str,
        &'a FftEngine,
        EngineConfig,
        MagnifyParams,
        (usize, usize),
    );
    let cases: Vec<Case> = vec![
        (
            "cpu fused",
            &cpu,
            EngineConfig::default(),
            params(BW2),
            (64, 96),
        ),
        (
            "cpu fused f16",
            &cpu,
            EngineConfig::default(),
            half.clone(),
            (64, 96),
        ),
        ("gpu round trip", &wg, rt, params(BW2), (64, 96)),
        (
            "gpu round trip stored filters",
            &wg,
            rt_stored,
            params(BW2),
            (64, 96),
        ),
        (
            "gpu round trip ideal",
            &wg,
            rt,
            params(Temporal::Ideal),
            (64, 96),
        ),
        (
            "cpu separate two alphas blur",
            &cpu,
            EngineConfig::default(),
            two.clone(),
            (64, 96),
        ),
        (
            "gpu separate two alphas blur",
            &wg,
            EngineConfig::default(),
            two,
            (64, 96),
        ),
        (
            "cpu ideal (coefficient cache)",
            &cpu,
            EngineConfig::default(),
            params(Temporal::Ideal),
            (64, 96),
        ),
        (
            "cpu ideal without the cache",
            &cpu,
            EngineConfig {
                no_coefficient_cache: true,
                ..Default::default()
            },
            params(Temporal::Ideal),
            (64, 96),
        ),
        ("cpu bluestein", &cpu, raw, params(BW2), (61, 97)),
        ("gpu bluestein", &wg, raw, params(Temporal::Ideal), (61, 97)),
    ];
    for (name, fft, config, p, (h, w)) in cases {
        let pl = Magnifier::plan(g, fft, h, w, &p, 64, &config).unwrap();
        let mag = Magnifier::from_plan(g, fft, pl.clone(), None, true).unwrap();
        let got = mag.encoded_traffic();
        let model: Vec<(String, usize, u64, u64)> = pl
            .model
            .stages
            .iter()
            .map(|s| {
                (
                    s.stage.clone(),
                    s.dispatches,
                    s.traffic.read,
                    s.traffic.written,
                )
            })
            .collect();
        let enc: Vec<(String, usize, u64, u64)> = got
            .iter()
            .map(|s| {
                (
                    s.stage.clone(),
                    s.dispatches,
                    s.traffic.read,
                    s.traffic.written,
                )
            })
            .collect();
        eprintln!(
            "{name}: {} dispatches, {} bytes per frame",
            pl.model.dispatches_per_frame, pl.model.bytes_per_frame
        );
        assert_eq!(model, enc, "{name}: model vs encoded frame");
        if mag.needs_analysis() {
            let a: Vec<(String, usize, u64, u64)> = mag
                .encoded_analysis_traffic()
                .iter()
                .map(|s| {
                    (
                        s.stage.clone(),
                        s.dispatches,
                        s.traffic.read,
                        s.traffic.written,
                    )
                })
                .collect();
            let m: Vec<(String, usize, u64, u64)> = pl
                .analysis_model
                .stages
                .iter()
                .map(|s| {
                    (
                        s.stage.clone(),
                        s.dispatches,
                        s.traffic.read,
                        s.traffic.written,
                    )
                })
                .collect();
            assert_eq!(m, a, "{name}: analysis model vs encoded frame");
        }
    }
    let _ = Execution::Passes;
}

/// Full HD on the test device: half-octave, K = 8 on symmetric crops needs more than
/// lavapipe's 128 MiB in one binding for its finest band group's Butterworth state, so the
/// plan keeps it per section; two frames magnify end to end (one-sided crops, the default). With α = 0 the output is the
/// frame without its high-pass residual: against the input ≥ 30 dB, and the same frame as a
/// plain reconstruction.
#[test]
fn full_hd_magnifies_on_the_test_device() {
    let Some(g) = crate::common::gpu() else {
        return;
    };
    let fft = FftEngine::new(g);
    let (h, w) = (1080, 1920);
    let mut p = params(BW2);
    p.alphas = vec![0.0];
    p.pyramid.depth = Depth::Reference;
    let limit = g.limits().max_storage_binding;
    // On symmetric crops the finest group's Butterworth state (16 B per coefficient) is over
    // one 128 MiB binding: the plan keeps it one buffer per section.
    let symmetric = EngineConfig {
        crops: Some(Crops::Symmetric),
        ..Default::default()
    };
    let sym = Magnifier::plan(g, &fft, h, w, &p, 2, &symmetric).unwrap();
    let over: Vec<_> = sym
        .groups
        .iter()
        .filter(|gp| gp.shape.coefficients() as u64 * 16 > limit)
        .collect();
    assert!(!over.is_empty());
    assert!(over
        .iter()
        .all(|gp| gp.state_layout == phasemag::phase::StateLayout::PerSection));
    assert!(sym.largest_binding() <= limit);
    // The default plan (one-sided crops, whose groups are smaller) runs.
    let pl = Magnifier::plan(g, &fft, h, w, &p, 2, &EngineConfig::default()).unwrap();
    assert!(pl.one_sided_levels > 0);
    assert!(pl.largest_binding() <= limit);
    let mut mag = Magnifier::from_plan(g, &fft, pl, None, true).unwrap();
    let frame = |dx: f64| -> Vec<f32> {
        (0..h * w)
            .map(|i| {
                let (y, x) = ((i / w) as f64, (i % w) as f64);
                let inside = (x - 900.0 - dx).abs() < 200.0 && (y - 540.0).abs() < 150.0;
                let tex = 0.05 * ((x * 0.05).sin() * (y * 0.07).cos());
                (if inside { 0.3 } else { 0.7 } + tex) as f32
            })
            .collect()
    };
    let f0 = frame(0.0);
    mag.set_reference(g, &f0).unwrap();
    let recon = mag.reconstruct(g, &f0).unwrap();
    for t in 0..2 {
        let f = frame(0.5 * t as f64);
        let out = mag.push(g, t, &f).unwrap().remove(0);
        let mse = out
            .iter()
            .zip(&f)
            .map(|(a, b)| ((a - b) as f64).powi(2))
            .sum::<f64>()
            / f.len() as f64;
        let psnr = 10.0 * (1.0 / mse).log10();
        eprintln!("1080p frame {t}: α = 0 output vs input {psnr:.1} dB");
        assert!(psnr >= 30.0, "frame {t}: {psnr:.1} dB");
        if t == 0 {
            let d = out
                .iter()
                .zip(&recon)
                .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
            assert!(d <= 1e-4, "α = 0 vs reconstruction: {d}");
        }
    }
}
