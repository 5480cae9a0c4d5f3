//! GPU FFT against rustfft in f64 on seeded random input.
//! Tolerance: relative L2 ≤ 1e-5 for forward and inverse; round trip ≤ 1e-6.

use crate::common::{gpu, rel_l2, Rng};
use phasemag::fft::{Direction, Execution, FftEngine, Images, Strided};
use phasemag::gpu::{Batch, Gpu, GpuBuffer};
use rustfft::num_complex::Complex64;
use rustfft::FftPlanner;

fn random(n: usize, seed: u64) -> Vec<[f32; 2]> {
    let mut r = Rng::new(seed);
    (0..n).map(|_| [r.next() as f32, r.next() as f32]).collect()
}

fn to_c64(x: &[[f32; 2]]) -> Vec<Complex64> {
    x.iter()
        .map(|v| Complex64::new(v[0] as f64, v[1] as f64))
        .collect()
}

/// f64 reference: 2-D (rows then columns) of `images` row-major h×w images.
fn reference_2d(
    x: &[[f32; 2]],
    h: usize,
    w: usize,
    images: usize,
    dir: Direction,
) -> Vec<Complex64> {
    let mut p = FftPlanner::<f64>::new();
    let (fr, fc) = match dir {
        Direction::Forward => (p.plan_fft_forward(w), p.plan_fft_forward(h)),
        Direction::Inverse => (p.plan_fft_inverse(w), p.plan_fft_inverse(h)),
    };
    let mut d = to_c64(x);
    for img in d.chunks_mut(h * w).take(images) {
        for row in img.chunks_mut(w) {
            fr.process(row);
        }
        let mut col = vec![Complex64::new(0.0, 0.0); h];
        for c in 0..w {
            for r in 0..h {
                col[r] = img[r * w + c];
            }
            fc.process(&mut col);
            for r in 0..h {
                img[r * w + c] = col[r];
            }
        }
    }
    if dir == Direction::Inverse {
        let s = 1.0 / (h * w) as f64;
        d.iter_mut().for_each(|v| *v *= s);
    }
    d
}

fn reference_rows(x: &[[f32; 2]], n: usize, dir: Direction) -> Vec<Complex64> {
    reference_2d(x, 1, n, x.len() / n, dir)
}

fn run(
    g: &Gpu,
    fft: &phasemag::fft::BoundFft,
    buf: &GpuBuffer,
    input: &[[f32; 2]],
) -> Vec<[f32; 2]> {
    g.write(buf, 0, input);
    let mut b = Batch::new();
    fft.encode(&mut b);
    g.submit(&b);
    g.read(buf, 0, input.len()).unwrap()
}

fn poison(g: &Gpu, bytes: usize) -> GpuBuffer {
    let buf = g.buffer("test data", bytes as u64).unwrap();
    g.write(&buf, 0, &vec![f32::NAN; bytes / 4]);
    buf
}

/// Global passes as on CPU adapters (twiddles in uniforms, column passes two columns per
/// invocation) and as on GPUs (storage twiddles, one column each), and workgroup-memory
/// transforms.
fn engines() -> [(Execution, FftEngine); 3] {
    use phasemag::fft::FftConfig;
    use phasemag::gpu::AdapterClass;
    let gpu_passes = FftConfig {
        rows: Execution::Passes,
        columns: Execution::Passes,
        ..FftConfig::for_class(AdapterClass::Gpu)
    };
    [
        (
            Execution::Passes,
            FftEngine::with_config(FftConfig::for_class(AdapterClass::Cpu)),
        ),
        (Execution::Passes, FftEngine::with_config(gpu_passes)),
        (
            Execution::Workgroup,
            FftEngine::with_config(FftConfig::for_class(AdapterClass::Gpu)),
        ),
    ]
}

#[test]
fn rows_1d_all_sizes() {
    let Some(g) = gpu() else { return };
    for (exec, eng) in engines() {
        rows_1d(g, &eng, exec);
    }
}

fn rows_1d(g: &Gpu, eng: &FftEngine, exec: Execution) {
    for &n in &[
        1usize, 2, 3, 5, 7, 8, 16, 64, 97, 360, 500, 1000, 1024, 4096, 1920, 499, 997,
    ] {
        // Several transforms per dispatch, so a leak between rows or workgroups shows.
        let batch = if n >= 1000 { 7 } else { 37 };
        let x = random(n * batch, n as u64);
        for dir in [Direction::Forward, Direction::Inverse] {
            let buf = poison(g, n * batch * 8);
            let f = eng.bind(g, &buf, Strided::rows(n, batch, 0), dir).unwrap();
            let y = run(g, &f, &buf, &x);
            let e = rel_l2(&y, &reference_rows(&x, n, dir));
            assert!(e <= 1e-5, "n={n} {dir:?} {exec:?}: rel L2 {e:e}");
        }
    }
}

#[test]
fn two_d_sizes() {
    let Some(g) = gpu() else { return };
    for (exec, eng) in engines() {
        two_d(g, &eng, exec);
    }
}

fn two_d(g: &Gpu, eng: &FftEngine, exec: Execution) {
    for &(h, w, images) in &[
        (8usize, 8usize, 3usize),
        (64, 64, 2),
        (97, 131, 2),
        (500, 1000, 1),
        (1000, 500, 1),
        (499, 997, 1),
        (1080, 1920, 1),
        (2048, 2048, 1),
    ] {
        let x = random(h * w * images, (h * 31 + w) as u64);
        for dir in [Direction::Forward, Direction::Inverse] {
            let buf = poison(g, h * w * images * 8);
            let f = eng
                .bind_2d(
                    g,
                    &buf,
                    Images {
                        offset: 0,
                        height: h,
                        width: w,
                        count: images,
                    },
                    dir,
                )
                .unwrap();
            let y = run(g, &f, &buf, &x);
            let e = rel_l2(&y, &reference_2d(&x, h, w, images, dir));
            assert!(e <= 1e-5, "{h}x{w}x{images} {dir:?} {exec:?}: rel L2 {e:e}");
        }
    }
}

#[test]
fn round_trip() {
    let Some(g) = gpu() else { return };
    let eng = FftEngine::new(g);
    for &(h, w) in &[
        (1usize, 1usize),
        (3, 5),
        (97, 131),
        (500, 1000),
        (256, 1024),
    ] {
        let x = random(h * w, 7 + h as u64);
        let buf = poison(g, h * w * 8);
        let f = eng
            .bind_2d(g, &buf, Images::one(h, w), Direction::Forward)
            .unwrap()
            .then(
                eng.bind_2d(g, &buf, Images::one(h, w), Direction::Inverse)
                    .unwrap(),
            );
        let y = run(g, &f, &buf, &x);
        let e = rel_l2(&y, &to_c64(&x));
        assert!(e <= 1e-6, "{h}x{w}: round trip rel L2 {e:e}");
    }
}

#[test]
fn offset_and_neighbours_untouched() {
    // A transform bound at an offset must not write outside its own elements.
    let Some(g) = gpu() else { return };
    let eng = FftEngine::new(g);
    let (h, w) = (12, 20);
    let off = 100;
    let total = off + h * w + 50;
    let x = random(total, 99);
    let buf = poison(g, total * 8);
    let f = eng
        .bind_2d(
            g,
            &buf,
            Images {
                offset: off,
                height: h,
                width: w,
                count: 1,
            },
            Direction::Forward,
        )
        .unwrap();
    let y = run(g, &f, &buf, &x);
    assert_eq!(&y[..off], &x[..off]);
    assert_eq!(&y[off + h * w..], &x[off + h * w..]);
    let e = rel_l2(
        &y[off..off + h * w],
        &reference_2d(&x[off..off + h * w], h, w, 1, Direction::Forward),
    );
    assert!(e <= 1e-5, "rel L2 {e:e}");
}
