// Phase-based displacement (Fleet-Jepson style) of one band group inside a region of interest.
// Per coefficient: local spatial frequency g = mean phase gradient of the reference band c_r and
// the current band c (radians per frame pixel, circular central differences; averaging the two
// frames cancels the second-order term of the shift), weight w = |c_r| |c| (amplitude^2), residual phase
// r = wrap(arg(c * conj(c_r)) + g . d_prev). The normal equations of min sum w (r + g . dd)^2
// need five sums per band image, which one workgroup per image reduces:
// out[5k ..] = (sum w gx^2, sum w gx gy, sum w gy^2, sum w gx r, sum w gy r).
// Host-supplied constants: WG (host struct: track::phase::TrackParams).

struct TrackParams {
    hb: u32,
    wb: u32,
    r0: u32,
    r1: u32,
    c0: u32,
    c1: u32,
    sx: f32,
    sy: f32,
    dx: f32,
    dy: f32,
    pad0: u32,
    pad1: u32,
}

// Bindings (declared by track::phase): coef (current band group), refc (the reference's),
// sums (five per band image), tp (TrackParams).

const PI: f32 = 3.14159265358979;
var<workgroup> red: array<array<f32, 5>, WG>;

fn wrap(x: f32) -> f32 {
    return x - 2.0 * PI * round(x / (2.0 * PI));
}

@compute @workgroup_size(WG)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let base = wid.x * tp.hb * tp.wb;
    let rw = tp.c1 - tp.c0;
    let count = (tp.r1 - tp.r0) * rw;
    var acc = array<f32, 5>(0.0, 0.0, 0.0, 0.0, 0.0);
    for (var e = lid; e < count; e += WG) {
        let i = tp.r0 + e / rw;
        let j = tp.c0 + e % rw;
        let jp = base + i * tp.wb + (j + 1u) % tp.wb;
        let jm = base + i * tp.wb + (j + tp.wb - 1u) % tp.wb;
        let ip = base + ((i + 1u) % tp.hb) * tp.wb + j;
        let im = base + ((i + tp.hb - 1u) % tp.hb) * tp.wb + j;
        let cr = refc[base + i * tp.wb + j];
        let c = coef[base + i * tp.wb + j];
        // Mean of the two one-sided phase differences of both frames (each stays inside
        // (-pi, pi] for bands up to Nyquist, unlike a two-pixel central difference).
        let gx = 0.25 * tp.sx * (carg(cmul(refc[jp], cconj(cr))) + carg(cmul(cr, cconj(refc[jm])))
            + carg(cmul(coef[jp], cconj(c))) + carg(cmul(c, cconj(coef[jm]))));
        let gy = 0.25 * tp.sy * (carg(cmul(refc[ip], cconj(cr))) + carg(cmul(cr, cconj(refc[im])))
            + carg(cmul(coef[ip], cconj(c))) + carg(cmul(c, cconj(coef[im]))));
        let w = sqrt(cabs2(cr) * cabs2(c));
        let r = wrap(carg(cmul(c, cconj(cr))) + gx * tp.dx + gy * tp.dy);
        acc[0] += w * gx * gx;
        acc[1] += w * gx * gy;
        acc[2] += w * gy * gy;
        acc[3] += w * gx * r;
        acc[4] += w * gy * r;
    }
    red[lid] = acc;
    workgroupBarrier();
    for (var s = WG / 2u; s > 0u; s = s / 2u) {
        if (lid < s) {
            for (var q = 0u; q < 5u; q++) {
                red[lid][q] += red[lid + s][q];
            }
        }
        workgroupBarrier();
    }
    if (lid == 0u) {
        for (var q = 0u; q < 5u; q++) {
            sums[wid.x * 5u + q] = red[0][q];
        }
    }
}
