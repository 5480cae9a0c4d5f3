// Temporal-filter state stored as IEEE binary16 (binding 2 of phase.wgsl): the pair (z1, z2)
// of Butterworth section s for coefficient i is one u32 at s·n + i (pack2x16float, core WGSL,
// so no SHADER_F16 feature is needed; arithmetic stays f32). Half the memory and traffic of
// f32 state. The ideal filter's accumulators are never stored this way (the host refuses), so
// acc_get / acc_set only keep this module type-correct.
@group(0) @binding(2) var<storage, read_write> state: array<u32>;

fn load_z(s: u32, i: u32, n: u32) -> vec2<f32> {
    return unpack2x16float(state[s * n + i]);
}

fn store_z(s: u32, i: u32, n: u32, z: vec2<f32>) {
    state[s * n + i] = pack2x16float(z);
}

fn acc_get(b: u32, i: u32, n: u32) -> vec2<f32> {
    return unpack2x16float(state[b * n + i]);
}

fn acc_set(b: u32, i: u32, n: u32, v: vec2<f32>) {
    state[b * n + i] = pack2x16float(v);
}
