// Butterworth state in binary16 (layout of state_f16.wgsl: (z1, z2) of section s for
// coefficient i packed in the u32 at s·n + i) read two coefficients at a time: coefficients e
// and e + 1 (e and n even) of section s are one vec2<u32>.
@group(0) @binding(2) var<storage, read_write> state: array<vec2<u32>>;

fn load_z_pair(s: u32, e: u32, n: u32) -> vec4<f32> {
    let v = state[(s * n + e) >> 1u];
    return vec4<f32>(unpack2x16float(v.x), unpack2x16float(v.y));
}

fn store_z_pair(s: u32, e: u32, n: u32, z: vec4<f32>) {
    state[(s * n + e) >> 1u] = vec2<u32>(pack2x16float(z.xy), pack2x16float(z.zw));
}
