// Butterworth state in f32 (layout of state_f32.wgsl: (z1, z2) of section s for coefficient i
// at vec2 index s·n + i) read two coefficients at a time: coefficients e and e + 1 (e and n
// even) of section s are one vec4 (z1, z2, z1', z2').
@group(0) @binding(2) var<storage, read_write> state: array<vec4<f32>>;

fn load_z_pair(s: u32, e: u32, n: u32) -> vec4<f32> {
    return state[(s * n + e) >> 1u];
}

fn store_z_pair(s: u32, e: u32, n: u32, z: vec4<f32>) {
    state[(s * n + e) >> 1u] = z;
}
