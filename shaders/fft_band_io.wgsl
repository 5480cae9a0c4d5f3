// Band I/O fused into the first and last Stockham passes of the pyramid's band transforms
// (layout: common/band_index.wgsl). With MODE_IO 1 the pass reads `src` as the full-frame
// spectrum and loads spectrum * filter for each band element (the crop and filter multiply of
// the build); with MODE_IO 2 the pass adds 2 * filter * output of all K bands into `dst` as the
// full-frame accumulator (the collapse), one read-modify-write per spectrum element.

@group(0) @binding(4) var<storage, read> filt: array<f32>;
@group(0) @binding(5) var<uniform> bp: BandParams;

fn band_load(e: u32) -> vec2<f32> {
    return src[band_full_index(bp, e)] * filt[e];
}

fn band_accumulate(e: u32, v: vec2<f32>) {
    let f = band_full_index(bp, e);
    dst[f] = dst[f] + v;
}
