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
    pad0: u32,
    pad1: u32,
}

fn signed_freq(i: u32, n: u32) -> i32 {
    return select(i32(i), i32(i) - i32(n), i >= n - n / 2u);
}

// Full-spectrum index of element e (any of the K bands) of a level's band storage.
fn band_full_index(p: BandParams, e: u32) -> u32 {
    let a = e % (p.hb * p.wb);
    let fi = signed_freq(a / p.wb, p.hb);
    let fj = signed_freq(a % p.wb, p.wb);
    let r = u32((fi + i32(p.full_h)) % i32(p.full_h));
    let c = u32((fj + i32(p.full_w)) % i32(p.full_w));
    return r * p.full_w + c;
}
