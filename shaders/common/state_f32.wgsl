// Temporal-filter state in f32 (binding 2 of phase.wgsl).
// Butterworth: z1 of section s at (2s)·n + i, z2 at (2s+1)·n + i.
// Ideal: real and imaginary part of bin b at (2b)·n + i and (2b+1)·n + i.
@group(0) @binding(2) var<storage, read_write> state: array<f32>;

fn load_z(s: u32, i: u32, n: u32) -> vec2<f32> {
    return vec2<f32>(state[(2u * s) * n + i], state[(2u * s + 1u) * n + i]);
}

fn store_z(s: u32, i: u32, n: u32, z: vec2<f32>) {
    state[(2u * s) * n + i] = z.x;
    state[(2u * s + 1u) * n + i] = z.y;
}

fn acc_get(k: u32) -> f32 {
    return state[k];
}

fn acc_set(k: u32, v: f32) {
    state[k] = v;
}
