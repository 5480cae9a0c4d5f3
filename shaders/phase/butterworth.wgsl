// Streaming Butterworth band-pass of the phase of one coefficient: a cascade of NSEC biquads
// in direct form II transposed. The composing module declares `ph_sos` (a uniform
// array<vec4<f32>, 2·NSEC + 2>: section s is (b0 b1 b2 a1) at 2s and (a2 0 0 0) at 2s + 1; a
// uniform because llvmpipe loads a storage buffer lane by lane even at a uniform index),
// `ph_params` and the state accessors load_z / store_z (phase::state).
fn butterworth_step(x0: f32, i: u32) -> f32 {
    var x = x0;
    for (var s = 0u; s < NSEC; s++) {
        let p = ph_sos[2u * s];
        let a2 = ph_sos[2u * s + 1u].x;
        let z = load_z(s, i);
        let y = p.x * x + z.x;
        store_z(s, i, vec2<f32>(p.y * x - p.w * y + z.y, p.z * x - a2 * y));
        x = y;
    }
    return x;
}
