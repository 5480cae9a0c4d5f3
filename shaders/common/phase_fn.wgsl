// Phase difference and the streaming Butterworth band-pass of one coefficient, shared by
// phase.wgsl and the fused collapse pass (fft_phase_io.wgsl). The including module declares
// `sos` (NSEC sections b0 b1 b2 a1 a2) and the state accessors (state_f32 / state_f16).

// arg(c * conj(r)): the wrapped difference in (-pi, pi], never a difference of two angles.
fn phase_diff(c: vec2<f32>, r: vec2<f32>) -> f32 {
    let re = c.x * r.x + c.y * r.y;
    let im = c.y * r.x - c.x * r.y;
    return atan2(im, re);
}

// Cascade of NSEC biquads (direct form II transposed) for coefficient i of n; updates the state.
fn butterworth_step(x0: f32, i: u32, n: u32) -> f32 {
    var x = x0;
    for (var s = 0u; s < NSEC; s++) {
        let b0 = sos[5u * s];
        let b1 = sos[5u * s + 1u];
        let b2 = sos[5u * s + 2u];
        let a1 = sos[5u * s + 3u];
        let a2 = sos[5u * s + 4u];
        let z = load_z(s, i, n);
        let y = b0 * x + z.x;
        store_z(s, i, n, vec2<f32>(b1 * x - a1 * y + z.y, b2 * x - a2 * y));
        x = y;
    }
    return x;
}
