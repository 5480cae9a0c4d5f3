// Where the cropped bands of one band group sit in the full-frame spectrum (host struct:
// pyramid::gpu::BandParams). The group's K bands share one crop, hb × wb about the signed
// full-grid frequency (off_r, off_c) (0, 0 for crops symmetric about DC), and are stored one
// after another. Crop element (i, j) is in unshifted (FFT) order: its signed frequency
// relative to the crop's centre is i (i < hb - hb/2) or i - hb; off_r plus that sits at row
// (freq mod H) of the unshifted full spectrum.

struct BandParams {
    full_h: u32,
    full_w: u32,
    hb: u32,
    wb: u32,
    k: u32,
    grid_x: u32,
    // 1 / hb in f32 (division-free crop row of a band row, see fft_params.wgsl).
    inv_hb: f32,
    // Signed full-grid frequency of the crop's centre (one-sided crops; 0 when symmetric).
    off_r: i32,
    off_c: i32,
    pad1: u32,
}

fn signed_freq(i: u32, n: u32) -> i32 {
    return select(i32(i), i32(i) - i32(n), i >= n - n / 2u);
}

// Signed full-grid row frequency of crop row i, and column frequency of crop column j (the
// crop lies inside the centred spectrum, so these are in [-H/2, H/2) and [-W/2, W/2)).
fn band_freq_row(p: BandParams, i: u32) -> i32 {
    return signed_freq(i, p.hb) + p.off_r;
}

fn band_freq_col(p: BandParams, j: u32) -> i32 {
    return signed_freq(j, p.wb) + p.off_c;
}

// Full-spectrum row of crop row i and column of crop column j (a select replaces the modulo).
fn band_row(p: BandParams, i: u32) -> u32 {
    let f = band_freq_row(p, i);
    return u32(select(f, f + i32(p.full_h), f < 0));
}

fn band_col(p: BandParams, j: u32) -> u32 {
    let f = band_freq_col(p, j);
    return u32(select(f, f + i32(p.full_w), f < 0));
}

// Full-spectrum index of element e (any of the K bands) of a level's band storage.
fn band_full_index(p: BandParams, e: u32) -> u32 {
    let a = e % (p.hb * p.wb);
    return band_row(p, a / p.wb) * p.full_w + band_col(p, a % p.wb);
}
