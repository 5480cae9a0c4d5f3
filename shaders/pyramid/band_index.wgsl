// Where the cropped bands of one pyramid level sit in the full-frame spectrum (host struct:
// pyramid::gpu::BandParams). All K orientations of a level share one crop size hb × wb and
// are stored one after another. Crop element (i, j) is in unshifted (FFT) order: its signed
// frequency is i (i < hb - hb/2) or i - hb, which sits at row (freq mod H) of the unshifted
// full spectrum.

struct BandParams {
    full_h: u32,
    full_w: u32,
    hb: u32,
    wb: u32,
    k: u32,
    grid_x: u32,
    // 1 / hb in f32 (division-free crop row of a band row, see fft_params.wgsl).
    inv_hb: f32,
    pad1: u32,
}

fn signed_freq(i: u32, n: u32) -> i32 {
    return select(i32(i), i32(i) - i32(n), i >= n - n / 2u);
}

// Full-spectrum row of crop row i and column of crop column j (|signed freq| < full size, so
// a select replaces the modulo).
fn band_row(p: BandParams, i: u32) -> u32 {
    let f = signed_freq(i, p.hb);
    return u32(select(f, f + i32(p.full_h), f < 0));
}

fn band_col(p: BandParams, j: u32) -> u32 {
    let f = signed_freq(j, p.wb);
    return u32(select(f, f + i32(p.full_w), f < 0));
}

// Full-spectrum index of element e (any of the K bands) of a level's band storage.
fn band_full_index(p: BandParams, e: u32) -> u32 {
    let a = e % (p.hb * p.wb);
    return band_row(p, a / p.wb) * p.full_w + band_col(p, a % p.wb);
}
