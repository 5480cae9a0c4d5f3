// Band I/O fused into the first and last Stockham passes of the pyramid's band transforms
// (layout: common/band_index.wgsl). Full-spectrum positions come from the pass's own row and
// column indices, with no integer division per element. With MODE_IO 1 the pass reads `src` as the full-frame
// spectrum and loads spectrum * filter for each band element (the crop and filter multiply of
// the build); with MODE_IO 2 the pass adds 2 * filter * output of all K bands into `dst` as the
// full-frame accumulator (the collapse), one read-modify-write per spectrum element.

@group(0) @binding(4) var<storage, read> filt: array<f32>;
@group(0) @binding(5) var<uniform> bp: BandParams;

// Element e of the band storage sits at full-spectrum row offset `row_off` (band_row · W) and
// crop column j.
// Where the filter is zero (half the crop: bands are one-sided) the spectrum is not read; on
// llvmpipe a masked-off lane skips its load.
fn band_load(e: u32, row_off: u32, j: u32) -> vec2<f32> {
    let f = filt[e];
    var v = vec2<f32>(0.0, 0.0);
    if (f != 0.0) {
        v = src[row_off + band_col(bp, j)] * f;
    }
    return v;
}

// Crop row i of the column whose full-spectrum column is `col`.
// Outside every band's support the sum is exactly zero and the accumulator is left alone.
fn band_accumulate(i: u32, col: u32, v: vec2<f32>) {
    if (any(v != vec2<f32>(0.0, 0.0))) {
        let f = band_row(bp, i) * bp.full_w + col;
        dst[f] = dst[f] + v;
    }
}
