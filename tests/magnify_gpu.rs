//! GPU pyramid and magnifier against the CPU f64 reference (tests/common/cpu_ref.rs), and the
//! physics of magnification measured on GPU output.
//! Tolerances: α = 0 round trip relative L2 ≤ 1e-5; whole method PSNR ≥ 50 dB (peak 1);
//! magnified motion (1+α)·δ within 2 %.

mod common;

use common::cpu_ref::{self, Params, Temporal as CpuTemporal};
use common::gpu;
use phasemag::fft::{Execution, FftEngine};
use phasemag::magnify::{Magnifier, MagnifyParams, Temporal};
use phasemag::pyramid::{FilterBank, Pyramid, PyramidSpec};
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

/// An engine with `exec` for rows and columns; global passes tuned as on CPU adapters (where
/// these tests run): twiddles in uniforms, two columns or butterflies per invocation.
fn engine(exec: Execution) -> FftEngine {
    let cpu = exec == Execution::Passes;
    FftEngine::with_execution(exec, exec)
        .with_uniform_twiddles(cpu)
        .with_paired_passes(cpu)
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

fn alpha_zero_round_trip(g: &phasemag::gpu::Gpu, fft: &FftEngine, exec: Execution) {
    for &(h, w) in &[(64usize, 64usize), (97, 131), (500, 1000)] {
        for kind in [Pyramid::Octave, Pyramid::HalfOctave] {
            for keep in [false, true] {
                let x = cpu_ref::noise(h * w, (h * w) as u64);
                let mut p = params(kind, 30.0, (1.0, 2.0), 0.0);
                p.keep_highpass = keep;
                p.temporal = Temporal::Butterworth { order: 1 };
                let mag = Magnifier::new(g, fft, h, w, &p, 1).unwrap();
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
    fft: &FftEngine,
    frames: &[Vec<f64>],
    h: usize,
    w: usize,
    p: &MagnifyParams,
) -> Vec<Vec<f32>> {
    let mut mag = Magnifier::new(g, fft, h, w, p, frames.len()).unwrap();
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
    let engines = [Execution::Passes, Execution::Workgroup].map(|e| (e, engine(e)));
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
    for (name, kind, temporal, sigma, attenuate, reference) in cases {
        let alpha = 8.0;
        let mut cp = Params::ideal(fs, 4.0, 6.0, alpha);
        cp.temporal = temporal;
        cp.sigma = sigma;
        cp.attenuate = attenuate;
        cp.reference_frame = reference;
        let bank = FilterBank::new(h, w, &PyramidSpec::new(kind)).unwrap();
        let expect = cpu_ref::magnify_clip(&frames, h, w, &bank, &cp);
        let mut p = params(kind, fs, (4.0, 6.0), alpha);
        p.temporal = match temporal {
            CpuTemporal::Ideal => Temporal::Ideal,
            CpuTemporal::Butterworth { order } => Temporal::Butterworth { order },
        };
        p.sigma = sigma;
        p.attenuate = attenuate;
        p.reference = reference;
        for (exec, fft) in &engines {
            let got = gpu_clip(g, fft, &frames, h, w, &p);
            let worst = got
                .iter()
                .zip(&expect)
                .map(|(a, b)| psnr(a, b))
                .fold(f64::INFINITY, f64::min);
            eprintln!("{name} {exec:?}: worst-frame PSNR vs CPU f64 {worst:.1} dB");
            assert!(worst >= 50.0, "{name} {exec:?}: PSNR {worst:.1} dB");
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
    let fft = FftEngine::new(g);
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
    use phasemag::magnify::plan_group_passes;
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
    let bank = FilterBank::new(h, w, &p.pyramid).unwrap();
    let all = plan_group_passes(&bank, &p, t_len, u64::MAX, u64::MAX).unwrap();
    assert_eq!(all.len(), 1);
    let largest = phasemag::pyramid::gpu::level_shapes(&bank)
        .iter()
        .map(|s| s.coefficients() as u64 * 8 * 3)
        .max()
        .unwrap();
    p.state_budget_bytes = largest;
    let passes = plan_group_passes(&bank, &p, t_len, p.state_budget_bytes, u64::MAX).unwrap();
    eprintln!("{} band groups in {} passes", all[0].len(), passes.len());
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

/// The fused paths (phase, filter update and amplification inside the collapse FFT's first
/// pass; amplification alone there with several α) against the separate dispatches of the
/// workgroup-memory execution, which the CPU reference checks above: Butterworth with
/// attenuate, f16 state, and two α (phase not fused). Tolerance: worst-frame PSNR ≥ 100 dB.
#[test]
fn fused_and_separate_dispatches_agree() {
    let Some(g) = gpu() else { return };
    let (h, w, t_len, fs) = (64, 96, 24, 64.0);
    let frames = moving_clip(h, w, t_len, fs, 5.0, 0.3);
    let fused = engine(Execution::Passes);
    let separate = FftEngine::with_execution(Execution::Workgroup, Execution::Workgroup);
    let run = |fft: &FftEngine, p: &MagnifyParams| -> Vec<Vec<f32>> {
        let mut mag = Magnifier::new(g, fft, h, w, p, t_len).unwrap();
        mag.set_reference(g, &to_f32(&frames[0])).unwrap();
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
    p.alphas = vec![4.0, 12.0];
    cases.push(("butterworth two alphas", p));
    for (name, p) in cases {
        let a = run(&fused, &p);
        let b = run(&separate, &p);
        assert_eq!(a.len(), b.len());
        let worst = a
            .iter()
            .zip(&b)
            .map(|(x, y)| {
                let y: Vec<f64> = y.iter().map(|&v| v as f64).collect();
                psnr(x, &y)
            })
            .fold(f64::INFINITY, f64::min);
        eprintln!("{name}: fused vs separate worst-frame PSNR {worst:.1} dB");
        assert!(worst >= 100.0, "{name}: {worst:.1} dB");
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
    let cpu_tuned = || engine(Execution::Passes);
    let gpu_tuned = || FftEngine::with_execution(Execution::Passes, Execution::Passes);
    let cases = [
        (64usize, 96usize, Pyramid::HalfOctave, false, true),
        (97, 131, Pyramid::HalfOctave, true, true),
        (97, 131, Pyramid::Octave, false, true),
        (64, 96, Pyramid::HalfOctave, false, false),
    ];
    for (h, w, kind, two_alpha, cpu) in cases {
        let make = if cpu { cpu_tuned } else { gpu_tuned };
        let (skip, full) = (make(), make().with_dead_skipping(false));
        let (t_len, fs) = (12, 64.0);
        let frames = moving_clip(h, w, t_len, fs, 5.0, 0.3);
        {
            let bank = FilterBank::new(h, w, &PyramidSpec::new(kind)).unwrap();
            let dead = bank.bands.iter().any(|b| {
                let f =
                    phasemag::pyramid::gpu::ifftshift_crop(&b.filter, b.crop.height, b.crop.width);
                let s =
                    phasemag::fft::BandSupport::from_filters(&f, 1, b.crop.height, b.crop.width);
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
                let run = |fft: &FftEngine| {
                    let mut mag = Magnifier::new(g, fft, h, w, &p, t_len).unwrap();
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
        let plan = Magnifier::memory_estimate(h, w, &p, t_len).unwrap().total + fft.scratch_bytes();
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
    let fft = engine(Execution::Passes);
    let (h, w, t_len, fs) = (64, 96, 16, 64.0);
    let frames: Vec<Vec<f32>> = moving_clip(h, w, t_len, fs, 5.0, 0.3)
        .iter()
        .map(|f| to_f32(f))
        .collect();
    let run = |sigma: f64| -> Magnifier {
        let mut p = params(Pyramid::HalfOctave, fs, (4.0, 6.0), 8.0);
        p.sigma = sigma;
        let mut mag = Magnifier::new(g, &fft, h, w, &p, t_len).unwrap();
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
