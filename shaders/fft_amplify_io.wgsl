// Amplification fused into the first Stockham pass of the collapse's band transform: the pass
// reads `src` as the band coefficients and loads c * exp(i alpha dphi) (common/amplify_fn.wgsl)
// instead of a separately amplified copy.

@group(0) @binding(4) var<storage, read> dphi: array<f32>;
@group(0) @binding(5) var<storage, read> refc: array<vec2<f32>>;
@group(0) @binding(6) var<uniform> ap: AmpParams;

fn amplify_load(e: u32) -> vec2<f32> {
    return amplified(src[e], refc[e], dphi[e], ap.alpha);
}
