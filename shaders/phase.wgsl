// Per-coefficient phase processing of the pyramid bands (all orientations of a level at once).
// The phase difference to the reference frame is arg(c * conj(c_ref)), the wrapped difference
// in (-pi, pi], never a difference of two angles.
// MODE 0 (Butterworth): dphi = cascade of NSEC biquads (direct form II transposed) of the
//                       phase difference; state holds (z1, z2) per section, section-major.
// MODE 1 (ideal, pass 1): for each kept DFT bin b, acc_b += dphi * bintw[b]
//                       (bintw[b] = exp(-2 pi i j_b t / T) of this frame t).
// MODE 2 (ideal, pass 2): dphi = scale * sum_b Re(acc_b * bintw[b])
//                       (bintw[b] = exp(+2 pi i j_b t / T), scale = 2 / T).
// Host-supplied constants: MODE, NSEC, NBINS, WG_X. The state binding and its accessors
// (load_z / store_z, acc_get / acc_set) come from common/state_f32.wgsl or state_f16.wgsl,
// phase_diff and butterworth_step from common/phase_fn.wgsl, the bin twiddles (binding 5,
// bin_tw) from common/bintw_uniform.wgsl or bintw_storage.wgsl.

struct PhaseParams {
    n: u32,
    grid_x: u32,
    pad0: u32,
    scale: f32,
}

@group(0) @binding(0) var<storage, read> coef: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read> refc: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read_write> dphi: array<f32>;
@group(0) @binding(4) var<uniform> sos: array<vec4<f32>, 2u * NSEC + 2u>;
@group(0) @binding(6) var<uniform> pp: PhaseParams;

fn phase_diff_at(i: u32) -> f32 {
    return phase_diff(coef[i], refc[i]);
}

@compute @workgroup_size(WG_X)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * (pp.grid_x * WG_X);
    let n = pp.n;
    if (i >= n) {
        return;
    }
    if (MODE == 0u) {
        dphi[i] = butterworth_step(phase_diff_at(i), i, n);
    } else if (MODE == 1u) {
        let x = phase_diff_at(i);
        for (var b = 0u; b < NBINS; b++) {
            acc_set(b, i, n, acc_get(b, i, n) + x * bin_tw(b));
        }
    } else {
        var y = 0.0;
        for (var b = 0u; b < NBINS; b++) {
            let w = bin_tw(b);
            let a = acc_get(b, i, n);
            y += a.x * w.x - a.y * w.y;
        }
        dphi[i] = pp.scale * y;
    }
}
