// Amplification of the band-passed phase as its own dispatch (common/amplify_fn.wgsl), where it
// cannot ride in the collapse's first FFT pass (fft_amplify_io.wgsl).
// Host-supplied constants: ATTENUATE, WG_X.

@group(0) @binding(0) var<storage, read> coef: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read> refc: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> dphi: array<f32>;
@group(0) @binding(3) var<storage, read_write> outc: array<vec2<f32>>;
@group(0) @binding(4) var<uniform> ap: AmpParams;

@compute @workgroup_size(WG_X)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * (ap.grid_x * WG_X);
    if (i >= ap.n) {
        return;
    }
    outc[i] = amplified(coef[i], refc[i], dphi[i], ap.alpha);
}
