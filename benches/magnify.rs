//! Magnification throughput: frames/s for the Table 1 size (1000 wide × 500 high, half-octave,
//! 8 orientations, ideal and Butterworth) and 1024×1024, plus GPU time per stage (timestamps);
//! Lagrangian magnification at the Table 1 size beside it (Butterworth: each frame measures the
//! field, filters, fills and renders, the whole per-frame cost).

use criterion::{criterion_group, criterion_main, Criterion};
use phasemag::fft::FftEngine;
use phasemag::frame::Frame;
use phasemag::gpu::Gpu;
use phasemag::lagrangian::{FieldSpec, LagrangianMagnifier};
use phasemag::magnify::{Magnification, Magnifier, MagnifyParams, Temporal};
use phasemag::video::synth::{render_frame, SynthParams};

fn bench_size(
    c: &mut Criterion,
    gpu: &Gpu,
    fft: &FftEngine,
    w: usize,
    h: usize,
    temporal: Temporal,
) {
    let sp = SynthParams {
        width: w,
        height: h,
        box_size: (h as f64 * 0.44).round(),
        ..SynthParams::default()
    };
    let frames: Vec<Vec<f32>> = (0..8).map(|t| render_frame(&sp, sp.time(t)).data).collect();
    let mut p = MagnifyParams::new(10.0, (4.0, 6.0), 125.0);
    p.temporal = temporal;
    let clip = 64;
    let t0 = std::time::Instant::now();
    let mut mag = Magnifier::new(gpu, fft, h, w, &p, clip).unwrap();
    eprintln!(
        "{w}x{h} {temporal:?}: setup {:.2} s (pipelines, filters)",
        t0.elapsed().as_secs_f64()
    );
    mag.set_reference(gpu, &frames[0]).unwrap();
    if mag.needs_analysis() {
        for t in 0..clip {
            mag.analyse(gpu, t, &frames[t % frames.len()]).unwrap();
        }
    }
    let (_, stages) = mag.push_timed(gpu, 0, &frames[1], true).unwrap();
    let total: f64 = stages.iter().map(|s| s.ms).sum();
    for s in &stages {
        eprintln!("  {:28} {:8.2} ms", s.stage, s.ms);
    }
    eprintln!("  GPU total {total:.1} ms/frame");
    let mut t = 1;
    c.bench_function(&format!("magnify {w}x{h} {temporal:?} (one frame)"), |b| {
        b.iter(|| {
            t = (t + 1) % clip;
            mag.push(gpu, t, &frames[t % frames.len()]).unwrap()
        })
    });
}

fn bench_lagrangian(c: &mut Criterion, gpu: &Gpu, fft: &FftEngine, w: usize, h: usize) {
    let sp = SynthParams {
        width: w,
        height: h,
        box_size: (h as f64 * 0.44).round(),
        ..SynthParams::default()
    };
    let frames: Vec<Frame> = (0..25).map(|t| render_frame(&sp, sp.time(t))).collect();
    let mut p = MagnifyParams::new(10.0, (4.0, 6.0), 125.0);
    p.temporal = Temporal::Butterworth { order: 2 };
    p.magnification = Magnification::Lagrangian(FieldSpec::default());
    let clip = 1 << 20;
    let mut lag = LagrangianMagnifier::new(gpu, fft, &frames[0], &p, clip).unwrap();
    let mut t = 0;
    c.bench_function(
        &format!("magnify {w}x{h} lagrangian Butterworth (one frame)"),
        |b| {
            b.iter(|| {
                let out = lag.push(t, &frames[t % frames.len()]).unwrap();
                t += 1;
                out
            })
        },
    );
}

fn benches(c: &mut Criterion) {
    let Ok(gpu) = Gpu::new() else {
        eprintln!("no GPU adapter: magnify benchmarks skipped");
        return;
    };
    let fft = FftEngine::new(&gpu);
    eprintln!("adapter: {}", gpu.summary().adapter);
    for temporal in [Temporal::Butterworth { order: 2 }, Temporal::Ideal] {
        bench_size(c, &gpu, &fft, 1000, 500, temporal);
    }
    bench_lagrangian(c, &gpu, &fft, 1000, 500);
    bench_size(
        c,
        &gpu,
        &fft,
        1024,
        1024,
        Temporal::Butterworth { order: 2 },
    );
}

criterion_group! {
    name = magnify;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(5));
    targets = benches
}
criterion_main!(magnify);
