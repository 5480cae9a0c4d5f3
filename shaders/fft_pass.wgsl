// One mixed-radix Stockham pass through global memory, all transforms of a batch at once.
// Host-supplied constants: N, RADIX, NS (product of the radices already done), DIR, WG_X,
// JFAST (true: neighbouring invocations take neighbouring butterflies of one transform, for
// contiguous rows; false: neighbouring transforms, for columns), J_GROUP (strided only: the
// butterfly index is the workgroup's y, the transform the invocation's x), ONE_GROUP (all transforms in
// one group of the layout, so no division finds a transform's start), FAST_DIV (the dispatch
// covers < 2^24 invocations: split the flat index without an integer division). The host
// replaces PASS_BATCH (lay.batch, or lay.bg when a pass accumulates over the bands) and, at the
// BUTTERFLY marker, inserts the generated butterfly (src/fft/codegen.rs): loads x0..x{RADIX-1},
// applies the pass twiddles, computes the small DFT in straight-line code and stores (or
// accumulates) every output. At the LIVE marker a pass over only the transforms that carry
// data (fft::gpu::BandSupport) maps its q (< lay.batch, the live count) to the transform's
// index from a uniform list.

@group(0) @binding(0) var<storage, read> src: array<vec2<f32>>;
@group(0) @binding(1) var<storage, read_write> dst: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read> tw: array<vec2<f32>>;
@group(0) @binding(3) var<uniform> lay: FftLayout;

const NB: u32 = N / RADIX;

@compute @workgroup_size(WG_X)
fn main(@builtin(global_invocation_id) gid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let flat = gid.x + gid.y * (lay.grid_x * WG_X);
    var j: u32;
    var q: u32;
    if (J_GROUP) {
        // Grid (transforms / WG_X, NB): every invocation of a workgroup has the same butterfly
        // j, so j, k and the twiddle indices are the same in every lane (llvmpipe then loads
        // each twiddle once instead of once per lane), and no division splits the index.
        q = gid.x;
        j = wid.y;
    } else if (JFAST) {
        j = flat % NB;
        q = flat / NB;
    } else if (FAST_DIV) {
        let d = divmod_small(flat, PASS_BATCH, lay.inv_batch);
        j = d.x;
        q = d.y;
    } else {
        q = flat % PASS_BATCH;
        j = flat / PASS_BATCH;
    }
    if (q >= PASS_BATCH || j >= NB) {
        return;
    }
    //@LIVE
    var base: u32;
    if (ONE_GROUP) {
        base = lay.offset + q * lay.bs0;
    } else if (FAST_DIV) {
        let g = divmod_small(q, lay.bg, lay.inv_bg);
        base = lay.offset + g.x * lay.bs1 + g.y * lay.bs0;
    } else {
        base = fft_base(lay, q);
    }
    let k = j % NS;
    let tb = lay.tw_off + k * (RADIX - 1u);
    let o = (j / NS) * NS * RADIX + k;
    //@BUTTERFLY
}
