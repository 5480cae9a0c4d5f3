// Per-coefficient phase processing of the pyramid bands (all orientations of a level at once).
// The phase difference to the reference frame is arg(c * conj(c_ref)), the wrapped difference
// in (-pi, pi], never a difference of two angles.
// MODE 0 (Butterworth): dphi = cascade of NSEC biquads (direct form II transposed) of the
//                       phase difference; state holds z1, z2 per section, section-major.
// MODE 1 (ideal, pass 1): for each kept DFT bin b, acc_b += dphi * bintw[b]
//                       (bintw[b] = exp(-2 pi i j_b t / T) of this frame t).
// MODE 2 (ideal, pass 2): dphi = scale * sum_b Re(acc_b * bintw[b])
//                       (bintw[b] = exp(+2 pi i j_b t / T), scale = 2 / T).
// Host-supplied constants: MODE, NSEC, NBINS, WG_X. The state binding and its accessors
// (load_z / store_z, acc_get / acc_set) come from common/state_f32.wgsl or state_f16.wgsl.

struct PhaseParams {
    n: u32,
    grid_x: u32,
    pad0: u32,
    scale: f32,
}

@group(0) @binding(0) var<storage, read> coef: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read> refc: array<vec2<f32>>;
@group(0) @binding(3) var<storage, read_write> dphi: array<f32>;
@group(0) @binding(4) var<storage, read> sos: array<f32>;
@group(0) @binding(5) var<storage, read> bintw: array<vec2<f32>>;
@group(0) @binding(6) var<uniform> pp: PhaseParams;

fn phase_diff(i: u32) -> f32 {
    let c = coef[i];
    let r = refc[i];
    // c * conj(r)
    let re = c.x * r.x + c.y * r.y;
    let im = c.y * r.x - c.x * r.y;
    return atan2(im, re);
}

@compute @workgroup_size(WG_X)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x + gid.y * (pp.grid_x * WG_X);
    let n = pp.n;
    if (i >= n) {
        return;
    }
    if (MODE == 0u) {
        var x = phase_diff(i);
        for (var s = 0u; s < NSEC; s++) {
            let b0 = sos[5u * s];
            let b1 = sos[5u * s + 1u];
            let b2 = sos[5u * s + 2u];
            let a1 = sos[5u * s + 3u];
            let a2 = sos[5u * s + 4u];
            let z = load_z(s, i, n);
            let y = b0 * x + z.x;
            store_z(s, i, n, vec2<f32>(b1 * x - a1 * y + z.y, b2 * x - a2 * y));
            x = y;
        }
        dphi[i] = x;
    } else if (MODE == 1u) {
        let x = phase_diff(i);
        for (var b = 0u; b < NBINS; b++) {
            let w = bintw[b];
            let kr = (2u * b) * n + i;
            let ki = (2u * b + 1u) * n + i;
            acc_set(kr, acc_get(kr) + x * w.x);
            acc_set(ki, acc_get(ki) + x * w.y);
        }
    } else {
        var y = 0.0;
        for (var b = 0u; b < NBINS; b++) {
            let w = bintw[b];
            y += acc_get((2u * b) * n + i) * w.x - acc_get((2u * b + 1u) * n + i) * w.y;
        }
        dphi[i] = pp.scale * y;
    }
}
