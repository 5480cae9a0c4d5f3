// Phase difference (as phase_fn.wgsl), Butterworth update and amplification (fft_phase_io.wgsl) fused into a
// first Stockham pass that takes butterflies j and j + 1 per invocation
// (fft::gpu::PassShape::pair): coefficients e and e + 1 (e even) as one vec4, and the state of
// each section for both as one vec4 (or vec2<u32> in f16) from the pair accessors
// (common/state_pair_f32.wgsl, state_pair_f16.wgsl). Needs an even coefficient count n.

@group(0) @binding(4) var<uniform> sos: array<vec4<f32>, 2u * NSEC + 2u>;
@group(0) @binding(5) var<storage, read> refc: array<vec4<f32>>;
@group(0) @binding(6) var<uniform> ap: AmpParams;

// butterworth_step of common/phase_fn.wgsl for coefficients e and e + 1 at once (x: their
// phase differences).
fn butterworth_step2(x0: vec2<f32>, e: u32, n: u32) -> vec2<f32> {
    var x = x0;
    for (var s = 0u; s < NSEC; s++) {
        let p = sos[2u * s];
        let a2 = sos[2u * s + 1u].x;
        // (z1, z2) of e, then of e + 1.
        let z = load_z_pair(s, e, n);
        let y = p.x * x + z.xz;
        let z1 = p.y * x - p.w * y + z.yw;
        let z2 = p.z * x - a2 * y;
        store_z_pair(s, e, n, vec4<f32>(z1.x, z2.x, z1.y, z2.y));
        x = y;
    }
    return x;
}

fn phase_amplify_load2(e: u32) -> vec4<f32> {
    let c = src[e >> 1u];
    let r = refc[e >> 1u];
    let x = vec2<f32>(carg(cmul(c.xy, cconj(r.xy))), carg(cmul(c.zw, cconj(r.zw))));
    let d = butterworth_step2(x, e, ap.n);
    return vec4<f32>(amplified(c.xy, r.xy, d.x, ap.alpha), amplified(c.zw, r.zw, d.y, ap.alpha));
}
