// Phase-based displacement at many points at once (the displacement field's measurement).
// The same normal equations as phase_track.wgsl (Fleet-Jepson: local spatial frequency g from
// the mean phase gradient of the reference and current bands, weight w = |c_r| |c|, residual
// phase r = wrap(arg(c conj(c_r)) + g . d)), summed over a small window around each point
// instead of one ROI, each point at its own current estimate d. One invocation per
// (point, band image), point-major: out[7 (p * count + b) ..] =
// (sum w gx^2, sum w gx gy, sum w gy^2, sum w gx r, sum w gy r, sum w, sum w r^2); the sixth is
// the point's structure (local amplitude^2), which masks points without any; the seventh gives
// the fit's residual (field::residual), which says whether the window holds one motion.
// WARPED (Lagrangian): the current band is read at the window pixel moved by the point's
// estimate, q = x + d (band px, fractional), and the residual is
// r = wrap(arg(c~(q) conj(c_r(x)))), so the first-order phase model enters only the normal
// equations' slope and not their fixed point (reading at whole band pixels and adding g . (d - n)
// kept the model's curvature bias over up to half a band pixel: 0.031 px RMS on the full-size
// Table 1 square). c~ is windowed-sinc interpolation of the band demodulated by its carrier
// k (the centroid of its squared gains, rad per band px, field::band_carrier):
//   c~(q) = sum_ab L(fx - a) L(fy - b) c(q0 + (a, b)) exp(i k . (f - (a, b))),
// q0 = floor(q), f = q - q0, L the Lanczos kernel of HALF lobes normalised to sum 1 on each axis,
// taps a, b = 1 - HALF .. HALF. Demodulated, a band's spectrum is centred, so the interpolation
// error is the kernel's at the band's half-width rather than at its carrier (up to pi per band
// px); docs/performance.md compares the kernels. f is the same at every window pixel
// (integer pixels moved by one d), so the taps' complex weights are made once per invocation,
// and the interpolation is separable: each source row's horizontal taps are summed once.
// Host-supplied constants: WG, WARPED, HALF, TAPS (= 2 HALF); FieldParams is field_params.wgsl.

// Bindings (declared by field): coef (current band group), refc (the reference's), slopes
// and ref_slopes (their phase slopes, phase_grad.wgsl), pts (x, y, dx, dy per point, frame
// px), carriers (one per band image of the group), sums (seven per point and band image), fp.

const PI: f32 = 3.14159265358979;

fn wrap(x: f32) -> f32 {
    return x - 2.0 * PI * round(x / (2.0 * PI));
}

// k modulo n for any integer k (a band is one period of a periodic image).
fn wrapped(k: i32, n: u32) -> u32 {
    return u32(((k % i32(n)) + i32(n)) % i32(n));
}

// The interpolation's complex tap weights along one axis for fraction f in [0, 1) and carrier
// k (rad per band px): L(f - o) exp(i k (f - o)) at offsets o = 1 - HALF .. HALF, L normalised;
// L(x) = HALF sin(pi x) sin(pi x / HALF) / (pi x)^2. The per-tap sines and phase factors come by
// rotation from one pair each (sin(pi (f - o)) = (-1)^o sin(pi f)), not one call per tap.
fn taps(f: f32, k: f32) -> array<vec2<f32>, TAPS> {
    var w: array<vec2<f32>, TAPS>;
    let half = f32(HALF);
    let o0 = 1.0 - half;
    let sf = sin(PI * f);
    // (cos, sin) of pi (f - o) / HALF, and of the step pi / HALF it falls by per tap.
    var t = vec2<f32>(cos(PI * (f - o0) / half), sin(PI * (f - o0) / half));
    let dt = vec2<f32>(cos(PI / half), sin(PI / half));
    // exp(i k (f - o)) and its factor per tap, exp(-i k).
    var e = vec2<f32>(cos(k * (f - o0)), sin(k * (f - o0)));
    let de = vec2<f32>(cos(k), -sin(k));
    var total = 0.0;
    for (var a = 0u; a < TAPS; a++) {
        let x = f - (o0 + f32(a));
        var v = 1.0;
        if (abs(x) > 1e-6) {
            // (-1)^o with o = 1 - HALF + a.
            let sign = select(1.0, -1.0, ((a + 1u + HALF) & 1u) == 1u);
            v = half * sign * sf * t.y / (PI * PI * x * x);
        }
        w[a] = v * e;
        total += v;
        t = vec2<f32>(t.x * dt.x + t.y * dt.y, t.y * dt.x - t.x * dt.y);
        e = cmul(e, de);
    }
    for (var a = 0u; a < TAPS; a++) {
        w[a] = w[a] / total;
    }
    return w;
}

// One window pixel's terms: reference pixel r_at, the current image's value c (read or
// interpolated) and the pixel c_at its slopes are read at, residual
// r = wrap(arg(c conj(c_r)) + g . d) (d = 0 when c was read at the estimate).
fn add_pixel(acc: ptr<function, array<f32, 7>>, r_at: u32, c_at: u32, c: vec2<f32>, d: vec2<f32>) {
    let cr = refc[r_at];
    // The two images' phase slopes (phase_grad.wgsl), averaged.
    let g = ref_slopes[r_at] + slopes[c_at];
    let gx = 0.25 * fp.sx * g.x;
    let gy = 0.25 * fp.sy * g.y;
    let w = sqrt(cabs2(cr) * cabs2(c));
    let r = wrap(carg(cmul(c, cconj(cr))) + gx * d.x + gy * d.y);
    (*acc)[0] += w * gx * gx;
    (*acc)[1] += w * gx * gy;
    (*acc)[2] += w * gy * gy;
    (*acc)[3] += w * gx * r;
    (*acc)[4] += w * gy * r;
    (*acc)[5] += w;
    (*acc)[6] += w * r * r;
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
    // WARPED: the estimate in band px, its whole and fractional parts, the nearest whole
    // pixels (where the current image's slopes are read) and the taps' weights.
    let db = vec2<f32>(pt.z * fp.sx, pt.w * fp.sy);
    let n0 = floor(db);
    let f = db - n0;
    let near = vec2<i32>(round(db));
    var kx: array<vec2<f32>, TAPS>;
    var ky: array<vec2<f32>, TAPS>;
    if (WARPED) {
        let k = carriers[b];
        kx = taps(f.x, k.x);
        ky = taps(f.y, k.y);
    }
    var acc = array<f32, 7>(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    if (!WARPED) {
        for (var i = i0; i < i1; i++) {
            for (var j = j0; j < j1; j++) {
                let at = base + i * fp.wb + j;
                add_pixel(&acc, at, at, coef[at], vec2<f32>(pt.z, pt.w));
            }
        }
    } else {
        // Column by column; down a column, each source row's horizontal taps once into a ring
        // of the last TAPS rows, and each window pixel from the ring's vertical taps (2 TAPS
        // multiply-adds per pixel instead of TAPS^2).
        let rows = i1 - i0;
        for (var j = j0; j < j1; j++) {
            let col0 = i32(j) + i32(n0.x) + 1 - i32(HALF);
            let cn = wrapped(i32(j) + near.x, fp.wb);
            var ring: array<vec2<f32>, TAPS>;
            for (var s = 0u; s < rows + TAPS - 1u; s++) {
                let row = base + wrapped(i32(i0 + s) + i32(n0.y) + 1 - i32(HALF), fp.hb) * fp.wb;
                var line = vec2<f32>(0.0, 0.0);
                for (var ta = 0; ta < i32(TAPS); ta++) {
                    line += cmul(kx[ta], coef[row + wrapped(col0 + ta, fp.wb)]);
                }
                ring[s % TAPS] = line;
                if (s + 1u >= TAPS) {
                    let i = i0 + s + 1u - TAPS;
                    var c = vec2<f32>(0.0, 0.0);
                    for (var tb = 0u; tb < TAPS; tb++) {
                        c += cmul(ky[tb], ring[(i - i0 + tb) % TAPS]);
                    }
                    let c_at = base + wrapped(i32(i) + near.y, fp.hb) * fp.wb + cn;
                    add_pixel(&acc, base + i * fp.wb + j, c_at, c, vec2<f32>(0.0, 0.0));
                }
            }
        }
    }
    for (var q = 0u; q < 7u; q++) {
        sums[item * 7u + q] = acc[q];
    }
}
