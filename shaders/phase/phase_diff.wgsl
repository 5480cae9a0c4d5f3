// arg(c * conj(r)): the wrapped phase difference in (-pi, pi] of a band coefficient c to the
// reference frame's coefficient r, never a difference of two angles (carg:
// common/complex.wgsl).
fn phase_diff(c: vec2<f32>, r: vec2<f32>) -> f32 {
    return carg(vec2<f32>(c.x * r.x + c.y * r.y, c.y * r.x - c.x * r.y));
}

// Per-group parameters of the phase stage (host struct: phase::PhaseParams).
struct PhaseParams {
    // Coefficients of the band group.
    n: u32,
    // Dispatch grid x extent (standalone kernel).
    grid_x: u32,
    pad0: u32,
    // Synthesis scale of the ideal filter (2 / T).
    scale: f32,
}
