// Layout of one batched 1-D transform pass (host struct: fft::gpu::FftLayout).
// Transform q (0 <= q < batch) starts at element
//   offset + (q / bg) * bs1 + (q % bg) * bs0
// and its elements are es apart.
struct FftLayout {
    batch: u32,
    es: u32,
    bg: u32,
    bs0: u32,
    bs1: u32,
    offset: u32,
    grid_x: u32,
    tw_off: u32,
    scale: f32,
    m: u32,
    inv_batch: f32,
    inv_bg: f32,
}

fn fft_base(l: FftLayout, q: u32) -> u32 {
    return l.offset + (q / l.bg) * l.bs1 + (q % l.bg) * l.bs0;
}

// a / d and a % d for a < 2^24 without an integer division (x86 has no vector divide, so
// llvmpipe would run one scalar division per lane): an f32 estimate with inv_d = 1/d, off by at
// most one, then corrected.
fn divmod_small(a: u32, d: u32, inv_d: f32) -> vec2<u32> {
    var q = u32(f32(a) * inv_d);
    var r = i32(a) - i32(q * d);
    if (r < 0) {
        q -= 1u;
        r += i32(d);
    } else if (r >= i32(d)) {
        q += 1u;
        r -= i32(d);
    }
    return vec2<u32>(q, u32(r));
}
