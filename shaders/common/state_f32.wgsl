// Temporal-filter state in f32 (binding 2 of phase.wgsl), one vec2 per (section or bin,
// coefficient) so each update is one load and one store.
// Butterworth: (z1, z2) of section s for coefficient i at s·n + i.
// Ideal: (re, im) of the accumulator of bin b for coefficient i at b·n + i.
@group(0) @binding(2) var<storage, read_write> state: array<vec2<f32>>;

fn load_z(s: u32, i: u32, n: u32) -> vec2<f32> {
    return state[s * n + i];
}

fn store_z(s: u32, i: u32, n: u32, z: vec2<f32>) {
    state[s * n + i] = z;
}

fn acc_get(b: u32, i: u32, n: u32) -> vec2<f32> {
    return state[b * n + i];
}

fn acc_set(b: u32, i: u32, n: u32, v: vec2<f32>) {
    state[b * n + i] = v;
}
