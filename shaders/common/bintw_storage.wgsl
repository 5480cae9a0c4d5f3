// The ideal filter's per-frame bin twiddles (phase.wgsl) as a storage buffer of (cos, sin), for
// clips whose kept bins do not fit the adapter's uniform binding.
@group(0) @binding(5) var<storage, read> bintw: array<vec2<f32>>;

fn bin_tw(b: u32) -> vec2<f32> {
    return bintw[b];
}
