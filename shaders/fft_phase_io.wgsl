// Phase difference, Butterworth update and amplification fused into the first Stockham pass of
// the collapse's band transform (one α, no phase blur): the pass reads `src` as the band
// coefficients of the current frame and loads c * exp(i alpha dphi) with dphi the band-passed
// phase difference to the reference (common/phase_fn.wgsl, common/amplify_fn.wgsl). The
// filter state (binding 7, from the state accessors) is updated in the same pass; the filtered
// phase itself lives only in registers (storing it cost llvmpipe ≈ 10 % of a frame).
// Host-supplied constants: NSEC, ATTENUATE.

@group(0) @binding(4) var<uniform> sos: array<vec4<f32>, 2u * NSEC + 2u>;
@group(0) @binding(5) var<storage, read> refc: array<vec2<f32>>;
@group(0) @binding(6) var<uniform> ap: AmpParams;

fn phase_amplify_load(e: u32) -> vec2<f32> {
    let c = src[e];
    let r = refc[e];
    let d = butterworth_step(phase_diff(c, r), e, ap.n);
    return amplified(c, r, d, ap.alpha);
}
