// Phase difference and the streaming Butterworth band-pass of one coefficient, shared by
// phase.wgsl and the fused collapse pass (fft_phase_io.wgsl). The including module declares
// `sos` (a uniform array<vec4<f32>, 2·NSEC + 2>: section s is (b0 b1 b2 a1) at 2s and (a2 0 0 0)
// at 2s + 1; a uniform because llvmpipe loads a storage buffer lane by lane even at a uniform
// index) and the state accessors (state_f32 / state_f16).

// arg(c * conj(r)): the wrapped difference in (-pi, pi], never a difference of two angles.
fn phase_diff(c: vec2<f32>, r: vec2<f32>) -> f32 {
    return carg(vec2<f32>(c.x * r.x + c.y * r.y, c.y * r.x - c.x * r.y));
}

// Cascade of NSEC biquads (direct form II transposed) for coefficient i of n; updates the state.
fn butterworth_step(x0: f32, i: u32, n: u32) -> f32 {
    var x = x0;
    for (var s = 0u; s < NSEC; s++) {
        let p = sos[2u * s];
        let b0 = p.x;
        let b1 = p.y;
        let b2 = p.z;
        let a1 = p.w;
        let a2 = sos[2u * s + 1u].x;
        let z = load_z(s, i, n);
        let y = b0 * x + z.x;
        store_z(s, i, n, vec2<f32>(b1 * x - a1 * y + z.y, b2 * x - a2 * y));
        x = y;
    }
    return x;
}
