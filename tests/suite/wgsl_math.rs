//! The shared WGSL math helpers on the adapter against f64 references: `carg` (the
//! branch-free atan2 of shaders/common/complex.wgsl that the phase kernels use).

use phasemag::gpu::{Access, Batch};
use phasemag::shaders::{self, compose};

#[test]
fn carg_matches_f64_atan2() {
    let Some(gpu) = crate::common::gpu() else {
        return;
    };
    let mut rng = crate::common::Rng::new(7);
    // Random angles and magnitudes over 40 decades, plus the axes, the octant boundaries, ±0
    // and values near the wrap at ±pi.
    let mut z: Vec<[f32; 2]> = (0..200_000)
        .map(|_| {
            let a = rng.next() * 2.0 * std::f64::consts::PI;
            let m = (rng.next() * 80.0).exp();
            [(m * a.cos()) as f32, (m * a.sin()) as f32]
        })
        .collect();
    for &(x, y) in &[
        (0.0f32, 0.0f32),
        (-0.0, 0.0),
        (1.0, 0.0),
        (-1.0, 0.0),
        (0.0, 1.0),
        (0.0, -1.0),
        (1.0, 1.0),
        (-1.0, 1.0),
        (-1.0, -1.0),
        (1.0, -1.0),
        (-1.0, 1e-7),
        (-1.0, -1e-7),
        (1.0, 0.41421356),
        (0.41421356, 1.0),
        (3e-30, -2e-30),
    ] {
        z.push([x, y]);
    }
    let n = z.len();
    let src = compose(
        &[],
        &[
            shaders::COMPLEX,
            "@group(0) @binding(0) var<storage, read> z: array<vec2<f32>>;
             @group(0) @binding(1) var<storage, read_write> out: array<f32>;
             @compute @workgroup_size(64)
             fn main(@builtin(global_invocation_id) g: vec3<u32>) {
                 let i = g.x + g.y * 64u * 1024u;
                 if (i < arrayLength(&z)) { out[i] = carg(z[i]); }
             }",
        ],
    );
    let k = gpu
        .kernel("carg test", &src, &[Access::Read, Access::ReadWrite])
        .unwrap();
    let zb = gpu.buffer_from("z", &z).unwrap();
    let ob = gpu.buffer("out", (n * 4) as u64).unwrap();
    gpu.write(&ob, 0, &vec![f32::NAN; n]);
    let b = gpu.bind(&k, [(&zb).into(), (&ob).into()]).unwrap();
    let groups = (n as u32).div_ceil(64);
    let mut batch = Batch::new();
    batch.dispatch(&k, &b, [1024, groups.div_ceil(1024), 1]);
    gpu.submit(&batch);
    let got: Vec<f32> = gpu.read(&ob, 0, n).unwrap();
    let mut worst = (0.0f64, [0.0f32; 2]);
    for (v, g) in z.iter().zip(&got) {
        if v[0] == 0.0 && v[1] == 0.0 {
            // No angle: carg defines it as 0 (atan2 would give ±0 or ±pi by the zeros' signs).
            assert_eq!(*g, 0.0, "carg({v:?})");
            continue;
        }
        let want = (v[1] as f64).atan2(v[0] as f64);
        // ±pi are the same angle; for (x<0, ±0) either sign is a valid arg here.
        let mut d = (*g as f64 - want).abs();
        d = d.min((2.0 * std::f64::consts::PI - d).abs());
        assert!(d.is_finite(), "carg({v:?}) = {g}");
        if d > worst.0 {
            worst = (d, *v);
        }
    }
    println!(
        "carg: worst error {:.3e} rad at {:?} over {n} arguments",
        worst.0, worst.1
    );
    assert!(
        worst.0 <= 3.5e-7,
        "carg worst error {:e} rad at {:?}",
        worst.0,
        worst.1
    );
}
