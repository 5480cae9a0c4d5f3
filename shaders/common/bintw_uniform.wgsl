// The ideal filter's per-frame bin twiddles (phase.wgsl) as a uniform: every lane reads the same
// bin, and llvmpipe loads a storage buffer lane by lane even at a uniform index. One bin per
// vec4 (cos, sin, 0, 0); NBINS_U = max(NBINS, 1).
@group(0) @binding(5) var<uniform> bintw: array<vec4<f32>, NBINS_U>;

fn bin_tw(b: u32) -> vec2<f32> {
    return bintw[b].xy;
}
