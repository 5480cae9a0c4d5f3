// Moving between the full-frame spectrum and the cropped bands of one pyramid level (layout:
// common/band_index.wgsl). Used where the FFT passes cannot do it themselves (workgroup-memory
// transforms; see fft_band_io.wgsl for the fused form).
// MODE 0 (build):    bands[k, i, j] = full[row, col] * filt[k, i, j]
// MODE 1 (collapse): full[row, col] += sum_k 2 * filt[k, i, j] * bands[k, i, j]
// Host-supplied constants: MODE, WG_X.

@group(0) @binding(0) var<storage, read_write> full: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read> filt: array<f32>;
@group(0) @binding(2) var<storage, read_write> bands: array<vec2<f32>>;
@group(0) @binding(3) var<uniform> bp: BandParams;

@compute @workgroup_size(WG_X)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let flat = gid.x + gid.y * (bp.grid_x * WG_X);
    let area = bp.hb * bp.wb;
    if (MODE == 0u) {
        if (flat >= area * bp.k) {
            return;
        }
        bands[flat] = full[band_full_index(bp, flat)] * filt[flat];
    } else {
        if (flat >= area) {
            return;
        }
        var sum = vec2<f32>(0.0, 0.0);
        for (var k = 0u; k < bp.k; k++) {
            let idx = k * area + flat;
            sum += 2.0 * filt[idx] * bands[idx];
        }
        let f = band_full_index(bp, flat);
        full[f] = full[f] + sum;
    }
}
