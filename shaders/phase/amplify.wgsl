// Amplification of one band coefficient c by its band-passed phase d: c * exp(i alpha d); with
// ATTENUATE, |c| * (r / |r|) * exp(i alpha d) (r: the reference frame's coefficient; motion
// outside the band removed). Needs `const ATTENUATE: bool`.

// Host struct: phase::amplify::AmpParams.
struct AmpParams {
    // Magnification factor.
    alpha: f32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

fn amplified(c: vec2<f32>, r: vec2<f32>, d: f32, alpha: f32) -> vec2<f32> {
    let th = alpha * d;
    let rot = vec2<f32>(cos(th), sin(th));
    var base = c;
    if (ATTENUATE) {
        let mag = length(c);
        let rl = length(r);
        base = select(vec2<f32>(mag, 0.0), r * (mag / rl), rl > 0.0);
    }
    return cmul(base, rot);
}
