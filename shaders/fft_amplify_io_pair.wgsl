// Amplification fused into a first Stockham pass that takes butterflies j and j + 1 per
// invocation (fft::gpu::PassShape::pair): coefficients e and e + 1 (e even) as one vec4.

@group(0) @binding(4) var<storage, read> dphi: array<vec2<f32>>;
@group(0) @binding(5) var<storage, read> refc: array<vec4<f32>>;
@group(0) @binding(6) var<uniform> ap: AmpParams;

fn amplify_load2(e: u32) -> vec4<f32> {
    let c = src[e >> 1u];
    let r = refc[e >> 1u];
    let d = dphi[e >> 1u];
    return vec4<f32>(amplified(c.xy, r.xy, d.x, ap.alpha), amplified(c.zw, r.zw, d.y, ap.alpha));
}
