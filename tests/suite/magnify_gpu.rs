//! GPU pyramid and magnifier against the CPU f64 reference (tests/common/cpu_ref.rs), and the
//! physics of magnification measured on GPU output.
//! Tolerances: α = 0 round trip relative L2 ≤ 1e-5; whole method PSNR ≥ 135 dB (peak 1; f32
//! rounding gives 141-146 dB, the same as before the engine rewrite);
//! magnified motion (1+α)·δ within 2 %.

use crate::common::cpu_ref::{self, Params, Temporal as CpuTemporal};
use crate::common::gpu;
use phasemag::fft::{Execution, FftConfig, FftEngine};
use phasemag::gpu::AdapterClass;
use phasemag::magnify::{Dataflow, EngineConfig, Magnifier, MagnifyParams, Temporal};
use phasemag::pyramid::gpu::FilterSource;
use phasemag::pyramid::{Crops, FilterBank, Pyramid, PyramidSpec};
use phasemag::temporal::Butterworth;
use std::f64::consts::PI;

fn params(kind: Pyramid, fs: f64, band: (f64, f64), alpha: f64) -> MagnifyParams {
    let mut p = MagnifyParams::new(alpha, band, fs);
    p.pyramid = PyramidSpec::new(kind);
    p
}

fn to_f32(x: &[f64]) -> Vec<f32> {
    x.iter().map(|&v| v as f32).collect()
}

fn rel_l2(a: &[f32], b: &[f64]) -> f64 {
    let (mut n, mut d) = (0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        n += (*x as f64 - y).powi(2);
        d += y * y;
    }
    (n / d).sqrt()
}

fn psnr(a: &[f32], b: &[f64]) -> f64 {
    let mse: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - y).powi(2))
        .sum::<f64>()
        / a.len() as f64;
    10.0 * (1.0 / mse).log10()
}

/// The lowest PSNR over the frames of two f32 clips.
fn worst_psnr(a: &[Vec<f32>], b: &[Vec<f32>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let y: Vec<f64> = y.iter().map(|&v| v as f64).collect();
            psnr(x, &y)
        })
        .fold(f64::INFINITY, f64::min)
}

/// An FFT engine and the plan overrides of one execution: global passes tuned as on CPU
/// adapters with the rows-first fused dataflow (what lavapipe runs), or workgroup-memory
/// transforms with the GPU's three-dispatch round trip (what GPUs run, forced here).
struct Engine {
    fft: FftEngine,
    config: EngineConfig,
}

fn engine(exec: Execution) -> Engine {
    match exec {
        // The CPU reference is of the unpadded (periodic) frame: Bluestein lengths stay.
        Execution::Passes => Engine {
            fft: FftEngine::with_config(FftConfig::for_class(AdapterClass::Cpu)),
            // One-sided crops forced (at these sizes the plan's default keeps them symmetric).
            config: EngineConfig {
                no_fast_padding: true,
                crops: Some(Crops::OneSided),
                ..Default::default()
            },
        },
        Execution::Workgroup => Engine {
            fft: FftEngine::with_config(FftConfig::for_class(AdapterClass::Gpu)),
            // As on GPUs: the round trip, and the band hooks computing the filters' gains.
            config: EngineConfig {
                dataflow: Some(Dataflow::RoundTrip),
                no_fast_padding: true,
                filters: Some(FilterSource::Computed),
                crops: Some(Crops::OneSided),
                ..Default::default()
            },
        },
    }
}

/// The engine with the phase stage forced into its own kernels (the separate dispatches).
fn separate(mut e: Engine) -> Engine {
    e.config.dataflow = Some(Dataflow::Separate);
    e
}

fn magnifier(
    g: &phasemag::gpu::Gpu,
    e: &Engine,
    h: usize,
    w: usize,
    p: &MagnifyParams,
    clip: usize,
) -> Magnifier {
    let plan = Magnifier::plan(g, &e.fft, h, w, p, clip, &e.config).unwrap();
    Magnifier::from_plan(g, &e.fft, plan, None, true).unwrap()
}

/// Both FFT executions: global passes (band crop/multiply and accumulate fused into the first
/// and last passes) and workgroup-memory transforms (separate band dispatches, as on GPUs).
#[test]
fn alpha_zero_round_trip_matches_cpu() {
    let Some(g) = gpu() else { return };
    for exec in [Execution::Passes, Execution::Workgroup] {
        alpha_zero_round_trip(g, &engine(exec), exec);
    }
}

fn alpha_zero_round_trip(g: &phasemag::gpu::Gpu, fft: &Engine, exec: Execution) {
    for &(h, w) in &[(64usize, 64usize), (97, 131), (500, 1000)] {
        for kind in [Pyramid::Octave, Pyramid::HalfOctave] {
            for keep in [false, true] {
                let x = cpu_ref::noise(h * w, (h * w) as u64);
                let mut p = params(kind, 30.0, (1.0, 2.0), 0.0);
                p.keep_highpass = keep;
                p.temporal = Temporal::Butterworth { order: 1 };
                let mag = magnifier(g, fft, h, w, &p, 1);
                let out = mag.reconstruct(g, &to_f32(&x)).unwrap();
                let bank = FilterBank::new(h, w, &PyramidSpec::new(kind)).unwrap();
                let s = cpu_ref::spectrum(&x, h, w);
                let bands = cpu_ref::build_from_spectrum(&s, &bank);
                let expect = cpu_ref::collapse(&bands, &s, &bank, keep);
                let e = rel_l2(&out, &expect);
                eprintln!("{h}x{w} {kind:?} keep_highpass={keep} {exec:?}: rel L2 {e:.2e}");
                assert!(
                    e <= 1e-5,
                    "{h}x{w} {kind:?} keep={keep} {exec:?}: rel L2 {e:e}"
                );
            }
        }
    }
}

/// A band-limited texture translated by A·sin(2π f t / fs) along x.
fn moving_clip(h: usize, w: usize, t_len: usize, fs: f64, f: f64, amp: f64) -> Vec<Vec<f64>> {
    let tex = cpu_ref::texture_spectrum_oriented(h, w, 0.1, 0.15, 0.2, 42);
    (0..t_len)
        .map(|t| {
            let f0 = cpu_ref::shifted_frame(&tex, h, w, amp * (2.0 * PI * f * t as f64 / fs).sin());
            f0.iter().map(|v| 0.5 + v).collect()
        })
        .collect()
}

fn gpu_clip(
    g: &phasemag::gpu::Gpu,
    fft: &Engine,
    frames: &[Vec<f64>],
    h: usize,
    w: usize,
    p: &MagnifyParams,
) -> Vec<Vec<f32>> {
    let mut mag = magnifier(g, fft, h, w, p, frames.len());
    mag.set_reference(g, &to_f32(&frames[p.reference])).unwrap();
    if mag.needs_analysis() {
        for (t, f) in frames.iter().enumerate() {
            mag.analyse(g, t, &to_f32(f)).unwrap();
        }
    }
    frames
        .iter()
        .enumerate()
        .map(|(t, f)| mag.push(g, t, &to_f32(f)).unwrap().remove(0))
        .collect()
}

/// Both FFT executions: fused band I/O and amplification in the FFT passes (global passes) and
/// separate dispatches (workgroup-memory transforms, as on GPUs).
#[test]
fn whole_method_matches_cpu_reference() {
    let Some(g) = gpu() else { return };
    let (h, w, t_len, fs) = (96, 160, 64, 64.0);
    let frames = moving_clip(h, w, t_len, fs, 5.0, 0.3);
    let cases: Vec<(&str, Pyramid, CpuTemporal, f64, bool, usize)> = vec![
        (
            "ideal half-octave",
            Pyramid::HalfOctave,
            CpuTemporal::Ideal,
            0.0,
            false,
            0,
        ),
        (
            "ideal octave sigma=2 ref=3",
            Pyramid::Octave,
            CpuTemporal::Ideal,
            2.0,
            false,
            3,
        ),
        (
            "butterworth-2 half-octave",
            Pyramid::HalfOctave,
            CpuTemporal::Butterworth { order: 2 },
            0.0,
            false,
            0,
        ),
        (
            "ideal attenuate quarter-octave",
            Pyramid::QuarterOctave,
            CpuTemporal::Ideal,
            0.0,
            true,
            0,
        ),
    ];
    let mut first = true;
    for (name, kind, temporal, sigma, attenuate, reference) in cases {
        let alpha = 8.0;
        let mut cp = Params::ideal(fs, 4.0, 6.0, alpha);
        cp.temporal = temporal;
        cp.sigma = sigma;
        cp.attenuate = attenuate;
        cp.reference_frame = reference;
        let mut p = params(kind, fs, (4.0, 6.0), alpha);
        p.temporal = match temporal {
            CpuTemporal::Ideal => Temporal::Ideal,
            CpuTemporal::Butterworth { order } => Temporal::Butterworth { order },
        };
        p.sigma = sigma;
        p.attenuate = attenuate;
        p.reference = reference;
        // The engine's bank (one-sided crops on its largest levels by default) is the CPU
        // reference's; the first case also runs every crop symmetric (the reference method's).
        // (Forced: at this size the plan's own choice is symmetric.)
        let crops: &[Option<Crops>] = if first {
            &[Some(Crops::OneSided), Some(Crops::Symmetric)]
        } else {
            &[Some(Crops::OneSided)]
        };
        first = false;
        let mut cpu_refs: Vec<Vec<Vec<f64>>> = Vec::new();
        for &c in crops {
            let mut expect: Option<(FilterBank, Vec<Vec<f64>>)> = None;
            for exec in [Execution::Passes, Execution::Workgroup] {
                let mut fft = engine(exec);
                fft.config.crops = c;
                let plan = Magnifier::plan(g, &fft.fft, h, w, &p, t_len, &fft.config).unwrap();
                // A phase blur keeps symmetric crops (σ is in their band pixels).
                let one_sided = c == Some(Crops::OneSided) && sigma == 0.0;
                assert_eq!(plan.one_sided_levels > 0, one_sided, "{name}");
                let (bank, want) = expect.get_or_insert_with(|| {
                    let bank = plan.bank().clone();
                    let want = cpu_ref::magnify_clip(&frames, h, w, &bank, &cp);
                    (bank, want)
                });
                assert_eq!(bank, plan.bank(), "{name}: one bank for both executions");
                let got = gpu_clip(g, &fft, &frames, h, w, &p);
                let worst = got
                    .iter()
                    .zip(want.iter())
                    .map(|(a, b)| psnr(a, b))
                    .fold(f64::INFINITY, f64::min);
                eprintln!("{name} {exec:?} crops {c:?}: worst-frame PSNR vs CPU f64 {worst:.1} dB");
                assert!(worst >= 135.0, "{name} {exec:?} {c:?}: PSNR {worst:.1} dB");
            }
            cpu_refs.push(expect.unwrap().1);
        }
        if let [one, sym] = &cpu_refs[..] {
            // The method change itself, in f64: what the amplification spreads beyond a
            // band's support aliases into a one-sided crop (measured 98.3 dB).
            let worst = one
                .iter()
                .zip(sym)
                .map(|(a, b)| psnr(&to_f32(a), b))
                .fold(f64::INFINITY, f64::min);
            eprintln!("{name}: CPU f64 one-sided against symmetric crops {worst:.1} dB");
            assert!(
                worst >= 90.0,
                "{name}: one-sided crops moved the output to {worst:.1} dB"
            );
        }
    }
}

fn motion(frames: &[Vec<f64>], out: &[Vec<f32>], h: usize, w: usize) -> Vec<f64> {
    out.iter()
        .map(|o| {
            let o: Vec<f64> = o.iter().map(|&v| v as f64).collect();
            cpu_ref::measure_shift_x(&frames[0], &o, h, w, 0.2)
        })
        .collect()
}

#[test]
fn physics_ideal_and_butterworth() {
    let Some(g) = gpu() else { return };
    let fft = engine(Execution::Passes);
    // Ideal: 32 frames at 32 fps, 4 Hz motion (an exact DFT bin), band 3-5 Hz, A = 0.1 px.
    let (h, w, t_len, fs, f, amp) = (64, 64, 32, 32.0, 4.0, 0.1);
    let frames = moving_clip(h, w, t_len, fs, f, amp);
    for alpha in [2.0, 5.0] {
        let p = params(Pyramid::Octave, fs, (3.0, 5.0), alpha);
        let out = gpu_clip(g, &fft, &frames, h, w, &p);
        let (a, q) = cpu_ref::sine_amplitude(&motion(&frames, &out, h, w), f, fs, 0..t_len);
        let ratio = a / (amp * (1.0 + alpha));
        eprintln!("GPU ideal α={alpha}: measured/(1+α)δ = {ratio:.4}");
        assert!(
            (ratio - 1.0).abs() < 0.02 && q.abs() < 0.02 * a,
            "ratio {ratio}"
        );
    }
    // Butterworth (order 1), motion at its centre frequency f_c (unit gain, zero phase there),
    // measured after the 1 % settling time. Documented lag: phase_at(f) of the design.
    let f_lo = 2.5;
    let tn = |x: f64| (PI * x / fs).tan();
    let f_hi = fs / PI * (tn(4.0).powi(2) / tn(f_lo)).atan();
    let bw = Butterworth::bandpass(1, fs, f_lo, f_hi).unwrap();
    let t_len = 96;
    let start = ((bw.settling_time(0.01) * fs).ceil() as usize).min(t_len / 2);
    let frames = moving_clip(48, 48, t_len, fs, 4.0, amp);
    let alpha = 4.0;
    let mut p = params(Pyramid::Octave, fs, (f_lo, f_hi), alpha);
    p.temporal = Temporal::Butterworth { order: 1 };
    let out = gpu_clip(g, &fft, &frames, 48, 48, &p);
    let (a, q) = cpu_ref::sine_amplitude(&motion(&frames, &out, 48, 48), 4.0, fs, start..t_len);
    let ratio = a / (amp * (1.0 + alpha));
    eprintln!(
        "GPU butterworth α={alpha}: measured/(1+α)δ = {ratio:.4} after frame {start}; phase lag at 4 Hz {:.2e} rad",
        bw.phase_at(4.0)
    );
    assert!(
        (ratio - 1.0).abs() < 0.02 && q.abs() < 0.02 * a,
        "ratio {ratio}"
    );
}

#[test]
fn bad_parameters_are_rejected() {
    let mut p = MagnifyParams::new(-1.0, (4.0, 6.0), 125.0);
    assert!(p.validate().unwrap_err().to_string().contains("alpha"));
    p.alphas = vec![2.0];
    p.band = (4.0, 70.0);
    assert!(p.validate().unwrap_err().to_string().contains("band"));
    p.band = (0.0, 6.0);
    assert!(p.validate().is_err());
    p.band = (4.0, 6.0);
    for bad in [-1.0, f64::NAN, 1.0e4] {
        p.sigma = bad;
        assert!(p.validate().unwrap_err().to_string().contains("sigma"));
    }
    p.sigma = phasemag::magnify::MAX_SIGMA;
    p.validate().unwrap();
}

#[test]
fn oversized_ideal_clip_is_refused_with_the_figure() {
    let Some(g) = gpu() else { return };
    let fft = FftEngine::new(g);
    // 20,000 frames at 125 fps keep ≈ 321 DFT bins per coefficient: far over one binding.
    let p = params(Pyramid::HalfOctave, 125.0, (4.0, 6.0), 5.0);
    let e = Magnifier::new(g, &fft, 512, 512, &p, 20_000)
        .unwrap_err()
        .to_string();
    assert!(e.contains("MiB") && e.contains("butterworth"), "{e}");
}

#[test]
fn ideal_clip_in_band_group_passes_equals_one_pass() {
    use phasemag::denoise::Denoise;
    use phasemag::frame::Frame;
    use phasemag::magnify::driver::magnify_clip;
    let Some(g) = gpu() else { return };
    let fft = FftEngine::new(g);
    let (h, w, t_len, fs) = (64, 96, 32, 32.0);
    let frames = moving_clip(h, w, t_len, fs, 4.0, 0.3);
    let mut p = params(Pyramid::HalfOctave, fs, (3.0, 5.0), 6.0);
    p.alphas = vec![3.0, 6.0];
    let run = |p: &MagnifyParams| {
        let mut out = vec![Vec::new(); t_len * 2];
        magnify_clip(
            g,
            &fft,
            p,
            &Denoise::None,
            t_len,
            |t| Ok(Frame::grey(w, h, to_f32(&frames[t]))),
            |t, a, f| {
                out[t * 2 + a] = f.data;
                Ok(())
            },
        )
        .unwrap();
        out
    };
    let one = run(&p);
    // A budget of the largest band group's state (3 kept DFT bins here) forces several passes.
    let plan = Magnifier::plan(g, &fft, h, w, &p, t_len, &EngineConfig::default()).unwrap();
    assert_eq!(plan.ideal_passes.len(), 1);
    let largest = plan
        .groups
        .iter()
        .map(|s| s.shape.coefficients() as u64 * 8 * 3)
        .max()
        .unwrap();
    p.state_budget_bytes = largest;
    let passes = Magnifier::plan(g, &fft, h, w, &p, t_len, &EngineConfig::default())
        .unwrap()
        .ideal_passes;
    eprintln!(
        "{} band groups in {} passes",
        plan.groups.len(),
        passes.len()
    );
    assert!(passes.len() >= 2, "{} passes", passes.len());
    let many = run(&p);
    for (a, b) in one.iter().zip(&many) {
        let d = a
            .iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0f32, f32::max);
        assert!(d < 1e-5, "passes differ from one pass by {d}");
    }
}

/// The fused dataflows (the CPU one: phase, filter update and amplification in the collapse's
/// first row pass; the GPU one: the three-dispatch round trip, with workgroup transforms) against
/// the separate dispatches (phase stage in its own kernel, the collapse loading the stored
/// phase) on the same execution: Butterworth with attenuate, f16 state, the ideal filter, and
/// two α (where both are separate). Tolerance: worst-frame PSNR ≥ 100 dB.
#[test]
fn fused_and_separate_dispatches_agree() {
    let Some(g) = gpu() else { return };
    let (h, w, t_len, fs) = (64, 96, 24, 64.0);
    let frames = moving_clip(h, w, t_len, fs, 5.0, 0.3);
    let run = |e: &Engine, p: &MagnifyParams| -> Vec<Vec<f32>> {
        let mut mag = magnifier(g, e, h, w, p, t_len);
        mag.set_reference(g, &to_f32(&frames[0])).unwrap();
        if mag.needs_analysis() {
            for (t, f) in frames.iter().enumerate() {
                mag.analyse(g, t, &to_f32(f)).unwrap();
            }
        }
        let mut out = Vec::new();
        for (t, f) in frames.iter().enumerate() {
            out.extend(mag.push(g, t, &to_f32(f)).unwrap());
        }
        out
    };
    let mut cases = Vec::new();
    let mut p = params(Pyramid::HalfOctave, fs, (4.0, 6.0), 8.0);
    p.temporal = Temporal::Butterworth { order: 2 };
    p.attenuate = true;
    cases.push(("butterworth attenuate", p.clone()));
    p.attenuate = false;
    p.state_precision = phasemag::magnify::StatePrecision::F16;
    cases.push(("butterworth f16 state", p.clone()));
    p.state_precision = phasemag::magnify::StatePrecision::F32;
    let mut q = p.clone();
    q.temporal = Temporal::Ideal;
    cases.push(("ideal", q));
    p.alphas = vec![4.0, 12.0];
    cases.push(("butterworth two alphas", p));
    // The ideal filter's coefficient cache against rebuilding the pyramid in its synthesis.
    for exec in [Execution::Passes, Execution::Workgroup] {
        let mut p = params(Pyramid::HalfOctave, fs, (4.0, 6.0), 8.0);
        p.temporal = Temporal::Ideal;
        let cached = engine(exec);
        let mut rebuilt = engine(exec);
        rebuilt.config.no_coefficient_cache = true;
        assert!(
            Magnifier::plan(g, &cached.fft, h, w, &p, t_len, &cached.config)
                .unwrap()
                .coefficient_cache
        );
        let a = run(&cached, &p);
        let b = run(&rebuilt, &p);
        assert!(a == b, "{exec:?}: the coefficient cache changes the output");
    }
    for exec in [Execution::Passes, Execution::Workgroup] {
        for (name, p) in &cases {
            let a = run(&engine(exec), p);
            let b = run(&separate(engine(exec)), p);
            assert_eq!(a.len(), b.len());
            let worst = worst_psnr(&a, &b);
            eprintln!("{name} {exec:?}: fused vs separate worst-frame PSNR {worst:.1} dB");
            assert!(worst >= 100.0, "{name} {exec:?}: {worst:.1} dB");
        }
    }
    // The filters' gains computed in the kernel (the GPU plan's choice) against read from
    // memory, in the round trip.
    for (name, p) in &cases[..3] {
        let a = run(&engine(Execution::Workgroup), p);
        let mut stored = engine(Execution::Workgroup);
        stored.config.filters = Some(FilterSource::Stored);
        let b = run(&stored, p);
        let worst = worst_psnr(&a, &b);
        eprintln!("{name}: computed vs stored filters worst-frame PSNR {worst:.1} dB");
        assert!(worst >= 100.0, "{name}: computed vs stored {worst:.1} dB");
    }
}

/// Skipping the rows (build) and columns (collapse) outside the filters' support is exact:
/// coefficients of every level and every magnified frame equal those of the full transforms
/// (f32 `==`), for both banks, even and odd sizes (paired and unpaired passes), the streaming
/// Butterworth (phase fused into the collapse) and two α (amplify fused), with the global
/// passes tuned for CPU adapters and for GPUs. The support really
/// has dead rows and columns at these sizes (asserted), so the skipping paths run.
#[test]
fn support_skipping_is_exact() {
    let Some(g) = gpu() else { return };
    // Global passes tuned as on CPU adapters, and as on GPUs (storage twiddles, one element
    // per invocation, strided passes split by division) for lengths beyond workgroup memory.
    // Both executions: global passes as on CPU adapters (rows-first fused collapse) and as
    // on GPUs beyond workgroup memory, and workgroup transforms with the round trip.
    let cpu_tuned = FftConfig::for_class(AdapterClass::Cpu);
    let gpu_passes = FftConfig {
        rows: Execution::Passes,
        columns: Execution::Passes,
        ..FftConfig::for_class(AdapterClass::Gpu)
    };
    let gpu_wg = FftConfig::for_class(AdapterClass::Gpu);
    let rt = EngineConfig {
        dataflow: Some(Dataflow::RoundTrip),
        ..Default::default()
    };
    let cases = [
        (
            64usize,
            96usize,
            Pyramid::HalfOctave,
            false,
            cpu_tuned,
            EngineConfig::default(),
        ),
        (
            97,
            131,
            Pyramid::HalfOctave,
            true,
            cpu_tuned,
            EngineConfig::default(),
        ),
        (
            97,
            131,
            Pyramid::Octave,
            false,
            cpu_tuned,
            EngineConfig::default(),
        ),
        (
            64,
            96,
            Pyramid::HalfOctave,
            false,
            gpu_passes,
            EngineConfig::default(),
        ),
        (64, 96, Pyramid::HalfOctave, false, gpu_wg, rt),
        (98, 132, Pyramid::HalfOctave, false, gpu_wg, rt),
    ];
    for (h, w, kind, two_alpha, cfg, config) in cases {
        let skip = Engine {
            fft: FftEngine::with_config(cfg),
            config,
        };
        let full = Engine {
            fft: FftEngine::with_config(FftConfig {
                skip_dead: false,
                ..cfg
            }),
            config,
        };
        let (t_len, fs) = (12, 64.0);
        let frames = moving_clip(h, w, t_len, fs, 5.0, 0.3);
        {
            let bank = FilterBank::new(h, w, &PyramidSpec::new(kind)).unwrap();
            let dead = bank.bands.iter().any(|b| {
                let f =
                    phasemag::pyramid::gpu::ifftshift_crop(&b.filter, b.crop.height, b.crop.width);
                let s = phasemag::pyramid::gpu::BandSupport::from_filters(
                    &f,
                    1,
                    b.crop.height,
                    b.crop.width,
                );
                let (r, c) = s.live_fractions();
                r < 1.0 && c < 1.0
            });
            assert!(dead, "{h}×{w} {kind:?}: no dead rows or columns to skip");
            let mut p = params(kind, fs, (4.0, 6.0), 8.0);
            p.temporal = Temporal::Butterworth { order: 2 };
            if two_alpha {
                p.alphas = vec![4.0, 12.0];
            }
            let name = if two_alpha { "two α" } else { "one α" };
            {
                let run = |e: &Engine| {
                    let mut mag = magnifier(g, e, h, w, &p, t_len);
                    mag.set_reference(g, &to_f32(&frames[0])).unwrap();
                    let mut out = Vec::new();
                    for (t, f) in frames.iter().enumerate() {
                        out.extend(mag.push(g, t, &to_f32(f)).unwrap());
                    }
                    let coef: Vec<Vec<[f32; 2]>> = (0..mag.pyramid().shapes().len())
                        .map(|l| mag.read_coefficients(g, l).unwrap())
                        .collect();
                    (out, coef)
                };
                let (a, ca) = run(&skip);
                let (b, cb) = run(&full);
                assert!(
                    ca == cb,
                    "{h}×{w} {kind:?} {name}: band coefficients differ"
                );
                assert!(a == b, "{h}×{w} {kind:?} {name}: magnified frames differ");
            }
        }
    }
}

/// The `Gpu`'s buffer ledger (what `phasemag bench` reports as device memory) counts what is
/// held: a buffer once however often it is cloned, released with its last clone; a magnifier
/// and its FFT engine give back everything they allocated, and what they held is of the size
/// the plan says (within a factor 1.5 either way at this small size). Runs on its own device:
/// other tests allocate on the shared one meanwhile.
#[test]
fn buffer_ledger_counts_held_device_memory() {
    if gpu().is_none() {
        return;
    }
    let g = phasemag::gpu::Gpu::new().expect("a second device on the adapter");
    // The readback staging buffer grows on first use and is kept: create it up front.
    let tmp = g.buffer("priming", 1 << 20).unwrap();
    g.read::<f32>(&tmp, 0, 1 << 18).unwrap();
    drop(tmp);
    let base = g.buffer_bytes().live;
    let b = g.buffer("ledger test", 1001).unwrap();
    let c = b.clone();
    assert_eq!(
        g.buffer_bytes().live,
        base + 1004,
        "rounded up to 4, counted once"
    );
    drop(b);
    assert_eq!(g.buffer_bytes().live, base + 1004, "a clone still holds it");
    drop(c);
    assert_eq!(g.buffer_bytes().live, base);

    let (h, w, t_len, fs) = (64, 96, 6, 64.0);
    let frames = moving_clip(h, w, t_len, fs, 5.0, 0.3);
    let mut p = params(Pyramid::HalfOctave, fs, (4.0, 6.0), 8.0);
    p.temporal = Temporal::Butterworth { order: 2 };
    let held = {
        let fft = FftEngine::new(&g);
        let mut mag = Magnifier::new(&g, &fft, h, w, &p, t_len).unwrap();
        mag.set_reference(&g, &to_f32(&frames[0])).unwrap();
        for (t, f) in frames.iter().enumerate() {
            mag.push(&g, t, &to_f32(f)).unwrap();
        }
        let held = g.buffer_bytes().live - base;
        let plan = Magnifier::memory_estimate(h, w, &p, t_len).unwrap().total;
        eprintln!("{h}×{w} magnifier holds {held} B of device buffers; plan {plan} B");
        assert!(
            held as f64 > plan as f64 / 1.5 && (held as f64) < plan as f64 * 1.5,
            "held {held} B, plan {plan} B"
        );
        held
    };
    assert_eq!(
        g.buffer_bytes().live,
        base,
        "magnifier and engine released all"
    );
    assert!(g.buffer_bytes().peak >= base + held);
}

/// The amplitude-weighted phase blur equals a CPU f64 blur of the same unblurred phase:
/// `blur(φ·a) / blur(a)`, `a = |c| + 1e-12`, separable Gaussian of σ with circular borders, per
/// band image. σ = 1, 2 and 5 px at 64×96 (half-octave, ideal 4-6 Hz) run both the
/// division-free wrap (radius + 8 ≤ side) and the `%` one (the coarse levels). The unblurred
/// phase and the coefficients come from a magnifier with σ = 0 on the same frames. Tolerance:
/// max |error| ≤ 1e-5 · max |φ| + 1e-7 rad per group.
#[test]
fn phase_blur_matches_cpu() {
    let Some(g) = gpu() else { return };
    // Symmetric crops for both runs (a phase blur keeps them; the plain run compares group
    // by group).
    let mut fft = separate(engine(Execution::Passes));
    fft.config.crops = Some(Crops::Symmetric);
    let (h, w, t_len, fs) = (64, 96, 16, 64.0);
    let frames: Vec<Vec<f32>> = moving_clip(h, w, t_len, fs, 5.0, 0.3)
        .iter()
        .map(|f| to_f32(f))
        .collect();
    let run = |sigma: f64| -> Magnifier {
        let mut p = params(Pyramid::HalfOctave, fs, (4.0, 6.0), 8.0);
        p.sigma = sigma;
        let mut mag = magnifier(g, &fft, h, w, &p, t_len);
        mag.set_reference(g, &frames[0]).unwrap();
        for (t, f) in frames.iter().enumerate() {
            mag.analyse(g, t, f).unwrap();
        }
        for (t, f) in frames.iter().enumerate().take(6) {
            mag.push(g, t, f).unwrap();
        }
        mag
    };
    let plain = run(0.0);
    let shapes = plain.pyramid().shapes();
    let (mut near, mut far) = (false, false);
    for sigma in [1.0f64, 2.0, 5.0] {
        let blurred = run(sigma);
        let radius = (3.0 * sigma).ceil() as i64;
        let wt: Vec<f64> = (0..=radius)
            .map(|d| (-((d * d) as f64) / (2.0 * sigma * sigma)).exp())
            .collect();
        for (l, s) in shapes.iter().enumerate() {
            let phi = plain
                .read_filtered_phase(g, l)
                .unwrap()
                .expect("ideal: stored");
            let c = plain.read_coefficients(g, l).unwrap();
            let got = blurred.read_filtered_phase(g, l).unwrap().expect("stored");
            let (hb, wb) = (s.height as i64, s.width as i64);
            near |= radius + 8 <= hb.min(wb);
            far |= radius + 8 > hb.min(wb);
            let area = (hb * wb) as usize;
            let mut worst = 0.0f64;
            let peak = phi.iter().fold(0.0f64, |m, &v| m.max((v as f64).abs()));
            for img in 0..s.count() {
                let at = |i: i64, j: i64| {
                    img * area + (i.rem_euclid(hb) * wb + j.rem_euclid(wb)) as usize
                };
                let amp = |k: usize| (c[k][0] as f64).hypot(c[k][1] as f64) + 1e-12;
                // Horizontal pass: (Σ w·φ·a, Σ w·a) per pixel; then vertical, then the ratio.
                let mut hx = vec![(0.0f64, 0.0f64); area];
                for i in 0..hb {
                    for j in 0..wb {
                        let mut acc = (0.0, 0.0);
                        for d in -radius..=radius {
                            let k = at(i, j + d);
                            let wd = wt[d.unsigned_abs() as usize];
                            acc.0 += wd * phi[k] as f64 * amp(k);
                            acc.1 += wd * amp(k);
                        }
                        hx[(i * wb + j) as usize] = acc;
                    }
                }
                for i in 0..hb {
                    for j in 0..wb {
                        let mut acc = (0.0, 0.0);
                        for d in -radius..=radius {
                            let v = hx[((i + d).rem_euclid(hb) * wb + j) as usize];
                            let wd = wt[d.unsigned_abs() as usize];
                            acc.0 += wd * v.0;
                            acc.1 += wd * v.1;
                        }
                        let k = at(i, j);
                        worst = worst.max((got[k] as f64 - acc.0 / acc.1).abs());
                    }
                }
            }
            assert!(
                worst <= 1e-5 * peak + 1e-7,
                "sigma {sigma}, group {l} ({hb}×{wb}): max error {worst:.3e} rad, peak {peak:.3e}"
            );
        }
    }
    assert!(near && far, "both wraps exercised");
}

/// The phase stage against a CPU f64 twin: from the GPU's own band coefficients of every frame
/// (read back), the f64 phase difference to the reference, filtered by the f64 Butterworth
/// cascade (streaming) or the f64 ideal DFT mask over the clip, equals the filtered phase the
/// GPU stores (separate dataflow, every band group). Coefficients whose phase difference comes
/// within 0.01 rad of ±π in any frame are left out (there f32 and f64 may wrap differently).
/// Tolerance: max |error| ≤ 2e-5 rad + 1e-5 · peak.
#[test]
fn phase_stage_matches_cpu() {
    use phasemag::temporal::{ideal_bandpass, ButterworthState};
    let Some(g) = gpu() else { return };
    let e = separate(engine(Execution::Passes));
    let (h, w, t_len, fs) = (48, 64, 20, 64.0);
    let frames: Vec<Vec<f32>> = moving_clip(h, w, t_len, fs, 5.0, 0.3)
        .iter()
        .map(|f| to_f32(f))
        .collect();
    for temporal in [Temporal::Butterworth { order: 2 }, Temporal::Ideal] {
        let mut p = params(Pyramid::HalfOctave, fs, (4.0, 9.0), 8.0);
        p.temporal = temporal;
        let mut mag = magnifier(g, &e, h, w, &p, t_len);
        let groups = mag.pyramid().shapes().len();
        mag.set_reference(g, &frames[0]).unwrap();
        let refc: Vec<Vec<[f32; 2]>> = (0..groups)
            .map(|k| mag.read_coefficients(g, k).unwrap())
            .collect();
        if mag.needs_analysis() {
            for (t, f) in frames.iter().enumerate() {
                mag.analyse(g, t, f).unwrap();
            }
        }
        // Per group: [t][coefficient] of the GPU's filtered phase and of the phase difference.
        let mut got = vec![Vec::new(); groups];
        let mut diff = vec![Vec::new(); groups];
        for (t, f) in frames.iter().enumerate() {
            mag.push(g, t, f).unwrap();
            for k in 0..groups {
                got[k].push(mag.read_filtered_phase(g, k).unwrap().expect("stored"));
                let c = mag.read_coefficients(g, k).unwrap();
                let d: Vec<f64> = c
                    .iter()
                    .zip(&refc[k])
                    .map(|(a, b)| {
                        let (a, b) = ([a[0] as f64, a[1] as f64], [b[0] as f64, b[1] as f64]);
                        (a[1] * b[0] - a[0] * b[1]).atan2(a[0] * b[0] + a[1] * b[1])
                    })
                    .collect();
                diff[k].push(d);
            }
        }
        let mut worst = 0.0f64;
        for k in 0..groups {
            let n = diff[k][0].len();
            let safe: Vec<bool> = (0..n)
                .map(|i| (0..t_len).all(|t| diff[k][t][i].abs() < std::f64::consts::PI - 0.01))
                .collect();
            let want: Vec<Vec<f64>> = match temporal {
                Temporal::Butterworth { order } => {
                    let bw = Butterworth::bandpass(order, fs, p.band.0, p.band.1).unwrap();
                    let mut st = ButterworthState::new(&bw, n);
                    (0..t_len)
                        .map(|t| {
                            let mut x = diff[k][t].clone();
                            st.process(&mut x);
                            x
                        })
                        .collect()
                }
                Temporal::Ideal => {
                    let mut out = vec![vec![0.0; n]; t_len];
                    for i in 0..n {
                        let series: Vec<f64> = (0..t_len).map(|t| diff[k][t][i]).collect();
                        let y = ideal_bandpass(&series, fs, p.band.0, p.band.1).unwrap();
                        for t in 0..t_len {
                            out[t][i] = y[t];
                        }
                    }
                    out
                }
            };
            let peak = want.iter().flatten().fold(0.0f64, |m, v| m.max(v.abs()));
            for t in 0..t_len {
                for i in (0..n).filter(|&i| safe[i]) {
                    let err = (got[k][t][i] as f64 - want[t][i]).abs();
                    worst = worst.max(err);
                    assert!(
                        err <= 2e-5 + 1e-5 * peak,
                        "{temporal:?} group {k} frame {t} coefficient {i}: GPU {} vs CPU {}",
                        got[k][t][i],
                        want[t][i]
                    );
                }
            }
        }
        eprintln!("{temporal:?}: filtered phase vs CPU f64, worst {worst:.2e} rad");
    }
}

/// `MagnifyJob::engine`'s FFT configuration reaches the run (`phasemag magnify
/// --fft-execution` used to plan with the adapter class's and ignore it), and the report says
/// which FFT and crops ran.
#[test]
fn magnify_recording_follows_the_engine_config() {
    use phasemag::magnify::driver::{magnify_recording, MagnifyJob};
    use phasemag::video::synth::{write_synth, SynthParams};
    let Some(g) = gpu() else { return };
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in");
    let sp = SynthParams {
        width: 64,
        height: 48,
        box_size: 16.0,
        p2p: 1.0,
        frames: 12,
        ..SynthParams::default()
    };
    write_synth(&input, &sp).unwrap();
    let mut p = MagnifyParams::new(5.0, (4.0, 6.0), sp.fps);
    p.temporal = Temporal::Butterworth { order: 2 };
    let run = |job: &MagnifyJob, name: &str| {
        magnify_recording(
            g,
            &input,
            &dir.path().join(name),
            None,
            job,
            &Default::default(),
            &phasemag::observe::Quiet,
        )
        .unwrap()
    };
    let mut job = MagnifyJob::new(p);
    let plain = run(&job, "plain");
    assert_eq!(plain.fft, FftConfig::for_class(g.class()));
    // 64×48 is below the size where the plan converts levels on its own.
    assert_eq!(plain.one_sided_levels, 0);
    let other = match plain.fft.rows {
        Execution::Passes => Execution::Workgroup,
        Execution::Workgroup => Execution::Passes,
    };
    job.engine.fft = Some(FftConfig {
        rows: other,
        columns: other,
        ..plain.fft
    });
    job.engine.crops = Some(Crops::OneSided);
    let forced = run(&job, "forced");
    assert_eq!((forced.fft.rows, forced.fft.columns), (other, other));
    assert!(forced.one_sided_levels >= 1, "{}", forced.one_sided_levels);
    assert_eq!(forced.frames, sp.frames);
}

/// Analysing the reference frame again (the same samples) copies its pyramid instead of
/// building it; the output equals that of building it: the reference frame analysed with one
/// sample one ulp away (built like any other frame). Global passes with and without the
/// coefficient cache, and the workgroup execution with it. The clip and parameters are the
/// ideal physics test's (64×64, octave, 32 frames at 32 fps, band 3-5 Hz), with α 8 and the
/// reference at frame 3. Tolerance: max |difference| ≤ 1e-5 per pixel (frames ≈ 0.5 ± 0.2;
/// without the copy the cached frame lacks its bands, an error of order 0.1).
#[test]
fn reference_frame_shortcut_equals_its_analysis() {
    let Some(g) = gpu() else { return };
    let (h, w, t_len, fs, r) = (64, 64, 32, 32.0, 3);
    let frames: Vec<Vec<f32>> = moving_clip(h, w, t_len, fs, 4.0, 0.1)
        .iter()
        .map(|f| to_f32(f))
        .collect();
    let mut nudged = frames[r].clone();
    nudged[0] = f32::from_bits(nudged[0].to_bits() + 1);
    let mut p = params(Pyramid::Octave, fs, (3.0, 5.0), 8.0);
    p.reference = r;
    for (exec, cache) in [
        (Execution::Passes, true),
        (Execution::Passes, false),
        (Execution::Workgroup, true),
    ] {
        let mut e = engine(exec);
        e.config.no_coefficient_cache = !cache;
        let run = |shortcut: bool| -> Vec<Vec<f32>> {
            let mut mag = magnifier(g, &e, h, w, &p, t_len);
            assert_eq!(mag.magnify_plan().coefficient_cache, cache, "{exec:?}");
            mag.set_reference(g, &frames[r]).unwrap();
            for (t, f) in frames.iter().enumerate() {
                let f = if t == r && !shortcut { &nudged } else { f };
                mag.analyse(g, t, f).unwrap();
            }
            frames
                .iter()
                .enumerate()
                .map(|(t, f)| mag.push(g, t, f).unwrap().remove(0))
                .collect()
        };
        let (built, copied) = (run(false), run(true));
        let worst = built
            .iter()
            .flatten()
            .zip(copied.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(
            worst <= 1e-5,
            "{exec:?}, cache {cache}: the copied reference moved a pixel by {worst:.3e}"
        );
    }
}
