// The pyramid build's crop and filter multiply fused into a first Stockham pass that takes
// butterflies j and j + 1 (so crop columns c and c + 1, c even) per invocation as vec4
// (fft::gpu::PassShape::pair). The pass declares `src` (the full-frame spectrum) as vec4; the
// same buffer is bound again as vec2 for the one column pair per band row that straddles the
// wrap from positive to negative frequencies (there the two columns are not neighbours in the
// full spectrum). Needs an even full-spectrum width, so that neighbouring columns start on a
// vec4 boundary.

@group(0) @binding(4) var<storage, read> filt: array<vec2<f32>>;
@group(0) @binding(5) var<uniform> bp: BandParams;
@group(0) @binding(6) var<storage, read> src2: array<vec2<f32>>;

// Elements e and e + 1 (e even) of the band storage: full-spectrum row offset `row_off`, crop
// columns c and c + 1. Where both filters are zero the spectrum is not read.
fn band_load2(e: u32, row_off: u32, c: u32) -> vec4<f32> {
    let f = filt[e >> 1u];
    var v = vec4<f32>(0.0, 0.0, 0.0, 0.0);
    if (any(f != vec2<f32>(0.0, 0.0))) {
        let ca = row_off + band_col(bp, c);
        let cb = row_off + band_col(bp, c + 1u);
        var s: vec4<f32>;
        if (cb == ca + 1u) {
            s = src[ca >> 1u];
        } else {
            s = vec4<f32>(src2[ca], src2[cb]);
        }
        v = s * vec4<f32>(f.x, f.x, f.y, f.y);
    }
    return v;
}
