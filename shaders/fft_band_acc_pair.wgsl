// The pyramid collapse's 2 · filter accumulate (fft_band_io.wgsl) fused into a last column
// pass that takes two neighbouring columns per invocation as vec4 (fft::gpu::PassShape::pair,
// layout in column pairs): crop columns 2p and 2p + 1. The pass declares `dst` (the full-frame
// accumulator) as vec4; needs an even full-spectrum width.

@group(0) @binding(4) var<storage, read> filt: array<vec2<f32>>;
@group(0) @binding(5) var<uniform> bp: BandParams;

// Add v to the complex at full-spectrum element f (one half of a vec4).
fn acc_half(f: u32, v: vec2<f32>) {
    if (any(v != vec2<f32>(0.0, 0.0))) {
        let a = dst[f >> 1u];
        dst[f >> 1u] = select(vec4<f32>(a.xy, a.zw + v), vec4<f32>(a.xy + v, a.zw), (f & 1u) == 0u);
    }
}

// Crop row i of column pair p; v = (sum of column 2p, sum of column 2p + 1). Outside every
// band's support the sums are exactly zero and the accumulator is left alone.
fn band_accumulate2(i: u32, p: u32, v: vec4<f32>) {
    if (any(v != vec4<f32>(0.0, 0.0, 0.0, 0.0))) {
        let row = band_row(bp, i) * bp.full_w;
        let ca = row + band_col(bp, 2u * p);
        let cb = row + band_col(bp, 2u * p + 1u);
        if (cb == ca + 1u) {
            dst[ca >> 1u] = dst[ca >> 1u] + v;
        } else {
            acc_half(ca, v.xy);
            acc_half(cb, v.zw);
        }
    }
}
