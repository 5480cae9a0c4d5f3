// The collapse's 2 · filter accumulate as its own kernel, for band transforms that cannot
// take it as their store hook (Bluestein lengths): one invocation per crop element sums the
// K bands of the group, pyr_acc[full] += sum_k 2 * filt[k, i, j] * bands[k, i, j]
// (layout: band_index.wgsl).
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let flat = gid.x + gid.y * (pyr_bp.grid_x * 64u);
    let area = pyr_bp.hb * pyr_bp.wb;
    if (flat >= area) {
        return;
    }
    var sum = vec2<f32>(0.0, 0.0);
    for (var k = 0u; k < pyr_bp.k; k++) {
        let idx = k * area + flat;
        sum += 2.0 * pyr_filt[idx] * pyr_bands[idx];
    }
    let f = band_full_index(pyr_bp, flat);
    pyr_acc[f] = pyr_acc[f] + sum;
}
