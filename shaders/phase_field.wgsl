// Phase-based displacement at many points at once (the displacement field's measurement).
// The same normal equations as phase_track.wgsl (Fleet-Jepson: local spatial frequency g from
// the mean phase gradient of the reference and current bands, weight w = |c_r| |c|, residual
// phase r = wrap(arg(c conj(c_r)) + g . d)), summed over a small window around each point
// instead of one ROI, each point at its own current estimate d. One invocation per
// (point, band image), point-major: out[6 (p * count + b) ..] =
// (sum w gx^2, sum w gx gy, sum w gy^2, sum w gx r, sum w gy r, sum w); the last is the
// point's structure (local amplitude^2), which masks points without any.
// WARPED (Lagrangian): the current band is read at the window pixel moved by the point's
// estimate rounded to whole band pixels, n, and only the remainder d - n enters the residual,
// r = wrap(arg(c(x + n) conj(c_r(x))) + g . (d - n)): the first-order phase model then spans
// at most half a band pixel instead of the whole displacement (no interpolation of the band).
// Host-supplied constants: WG, WARPED; FieldParams is field_params.wgsl.

// Bindings (declared by field): coef (current band group), refc (the reference's), slopes
// and ref_slopes (their phase slopes, phase_grad.wgsl), pts (x, y, dx, dy per point, frame
// px), sums (six per point and band image), fp.

const PI: f32 = 3.14159265358979;

fn wrap(x: f32) -> f32 {
    return x - 2.0 * PI * round(x / (2.0 * PI));
}

// One invocation per (point, band image): windows are small (a few band pixels on a side), so
// a serial loop beats a workgroup reduction with its barriers.
@compute @workgroup_size(WG)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(num_workgroups) nwg: vec3<u32>) {
    let item = gid.x + gid.y * nwg.x * WG;
    if (item >= fp.npts * fp.count) {
        return;
    }
    let p = item / fp.count;
    let b = item % fp.count;
    let pt = pts[p];
    let base = b * fp.hb * fp.wb;
    let cx = pt.x * fp.sx;
    let cy = pt.y * fp.sy;
    let i0 = u32(clamp(floor(cy - fp.ry), 0.0, f32(fp.hb - 1u)));
    let i1 = u32(clamp(ceil(cy + fp.ry), f32(i0 + 1u), f32(fp.hb)));
    let j0 = u32(clamp(floor(cx - fp.rx), 0.0, f32(fp.wb - 1u)));
    let j1 = u32(clamp(ceil(cx + fp.rx), f32(j0 + 1u), f32(fp.wb)));
    // Whole band pixels of the estimate (0 unless WARPED), as non-negative offsets mod the size.
    var ni = 0i;
    var nj = 0i;
    if (WARPED) {
        ni = i32(round(pt.w * fp.sy));
        nj = i32(round(pt.z * fp.sx));
    }
    let oi = u32(((ni % i32(fp.hb)) + i32(fp.hb)) % i32(fp.hb));
    let oj = u32(((nj % i32(fp.wb)) + i32(fp.wb)) % i32(fp.wb));
    let rest = vec2<f32>(pt.z - f32(nj) / fp.sx, pt.w - f32(ni) / fp.sy);
    var acc = array<f32, 6>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for (var i = i0; i < i1; i++) {
        for (var j = j0; j < j1; j++) {
            // The current band's pixel (moved by n).
            let ci = (i + oi) % fp.hb;
            let cj = (j + oj) % fp.wb;
            let r_at = base + i * fp.wb + j;
            let c_at = base + ci * fp.wb + cj;
            let cr = refc[r_at];
            let c = coef[c_at];
            // The two images' phase slopes (phase_grad.wgsl), averaged.
            let g = ref_slopes[r_at] + slopes[c_at];
            let gx = 0.25 * fp.sx * g.x;
            let gy = 0.25 * fp.sy * g.y;
            let w = sqrt(cabs2(cr) * cabs2(c));
            let r = wrap(carg(cmul(c, cconj(cr))) + gx * rest.x + gy * rest.y);
            acc[0] += w * gx * gx;
            acc[1] += w * gx * gy;
            acc[2] += w * gy * gy;
            acc[3] += w * gx * r;
            acc[4] += w * gy * r;
            acc[5] += w;
        }
    }
    for (var q = 0u; q < 6u; q++) {
        sums[item * 6u + q] = acc[q];
    }
}
