// A band filter's gain evaluated where it is used instead of read from memory (host struct:
// pyramid::gpu::GainParams; the host design in f64 is pyramid::filters, and its f32 copy is
// what the stored variant reads). One group: one level, its bands in storage order.
//
// Frequencies (fy, fx) are signed full-grid indices; the normalised point is
// (x, y) = (fx / (W/2), fy / (H/2)), rad = |(x, y)|. The angular factor of the band at
// orientation θ is sqrt(c_K) cos(a)^(K-1) for |a| < π/2, a = angle - θ; here cos(a) is
// (x cos θ + y sin θ) / rad, so no atan2 and no wrap. The radial factor is
//   octave-type: hi(rad, b_{l+1}) · lo(rad, b_l), hi = |cos(l π/(2t))| between, with
//                l = log2(rad / b), and lo = |sin(l π/(2t))| (= sqrt(1 - hi²) without the
//                cancellation);
//   smooth:      sqrt(c₆) cos⁶(ρ - shift) for |ρ - shift| < π/2,
//                ρ = (ht + log2 rad) / ht · rho_scale.
// DC is 0, and on smooth banks the first centred row / column of an even size (edge_y /
// edge_x; otherwise a value no index reaches).

struct GainParams {
    // 0: octave-type radial, 1: smooth windows.
    windowed: u32,
    // K - 1, the angular power.
    power: u32,
    edge_y: i32,
    edge_x: i32,
    half_h: f32,
    half_w: f32,
    sqrt_c: f32,
    // Octave-type: log2 b_l (outer), log2 b_{l+1} (inner), t and π / (2t).
    log2_outer: f32,
    log2_inner: f32,
    t: f32,
    half_pi_over_t: f32,
    // Smooth: ht, rho_scale, the window's shift, sqrt(c₆).
    ht: f32,
    rho_scale: f32,
    shift: f32,
    sqrt_c6: f32,
    pad0: u32,
    // (cos θ, sin θ, conjugate, 0) of the group's bands in storage order; conjugate 1: the
    // band is held as its conjugate, its gain read at the periodic mirror frequency.
    orient: array<vec4<f32>, 16>,
}

fn gain_radial(rad: f32) -> f32 {
    let lr = log2(rad);
    if (pyr_gain.windowed == 1u) {
        let d = (pyr_gain.ht + lr) / pyr_gain.ht * pyr_gain.rho_scale - pyr_gain.shift;
        if (abs(d) >= 1.5707963267948966) {
            return 0.0;
        }
        let c = cos(d);
        let c2 = c * c;
        return pyr_gain.sqrt_c6 * c2 * c2 * c2;
    }
    // lo(rad, b_l): 0 at and above b_l.
    let lo_l = lr - pyr_gain.log2_outer;
    if (lo_l >= 0.0) {
        return 0.0;
    }
    var lo = 1.0;
    if (lo_l > -pyr_gain.t) {
        lo = abs(sin(lo_l * pyr_gain.half_pi_over_t));
    }
    // hi(rad, b_{l+1}): 0 at and below b_{l+1}·2^-t.
    let hi_l = lr - pyr_gain.log2_inner;
    var hi = 1.0;
    if (hi_l <= -pyr_gain.t) {
        hi = 0.0;
    } else if (hi_l < 0.0) {
        hi = abs(cos(hi_l * pyr_gain.half_pi_over_t));
    }
    return hi * lo;
}

// The periodic mirror -f of signed frequency f on a grid of n = 2·half: -f, except the
// first centred index of an even size (f = -n/2), which is its own mirror.
fn mirror_freq(f: i32, half: f32) -> i32 {
    return select(-f, f, f32(-f) >= half);
}

// Gain of band b (storage order within the group) at signed frequency (fy0, fx0).
fn band_gain(b: u32, fy0: i32, fx0: i32) -> f32 {
    let o = pyr_gain.orient[b];
    var fy = fy0;
    var fx = fx0;
    if (o.z > 0.5) {
        fy = mirror_freq(fy0, pyr_gain.half_h);
        fx = mirror_freq(fx0, pyr_gain.half_w);
    }
    if ((fy == 0 && fx == 0) || fy == pyr_gain.edge_y || fx == pyr_gain.edge_x) {
        return 0.0;
    }
    let x = f32(fx) / pyr_gain.half_w;
    let y = f32(fy) / pyr_gain.half_h;
    let rad = sqrt(x * x + y * y);
    let c = (x * o.x + y * o.y) / rad;
    if (c <= 0.0) {
        return 0.0;
    }
    var a = pyr_gain.sqrt_c;
    for (var i = 0u; i < pyr_gain.power; i++) {
        a *= c;
    }
    return a * gain_radial(rad);
}

// Gain of element e of a group's band storage (band-major, crop rows, crop columns; the
// layout of the stored filters).
fn gain_at(p: BandParams, e: u32) -> f32 {
    let area = p.hb * p.wb;
    let b = e / area;
    let a = e - b * area;
    let i = a / p.wb;
    let j = a - i * p.wb;
    return band_gain(b, band_freq_row(p, i), band_freq_col(p, j));
}
