// Full-frame steps around the pyramid (pyramid::gpu composes one kernel per step):
// load:     pyr_spectrum[i] = (pyr_frame[src(i)], 0) over the padded grid; src maps a padded
//           pixel into the frame (pad_mode 0 none, 1 zero outside, 2 half-sample reflect,
//           3 edge replicate)
// residual: pyr_acc[i] = pyr_spectrum[i] * pyr_resid[i]  (resid = lo^2, + hi^2 with
//           --keep-highpass)
// store:    pyr_frame[j] = pyr_acc[pos(j)].x over the frame: its window of the padded grid
//           (after the inverse FFT)
// clear:    pyr_acc[i] = 0 (a partial collapse without the residual)

// Host struct: pyramid::gpu::FrameParams.
struct FrameParams {
    n: u32,        // elements this dispatch covers (padded grid; frame pixels for the store)
    grid_x: u32,
    full_w: u32,   // padded grid columns
    inner_h: u32,  // frame rows
    inner_w: u32,  // frame columns
    top: u32,      // rows above the frame
    left: u32,     // columns left of the frame
    pad_mode: u32, // 0 none, 1 zero, 2 reflect, 3 replicate
}

// Half-sample symmetric index into 0..n (period 2n).
fn reflect_index(x: i32, n: i32) -> i32 {
    let p = 2 * n;
    var m = x % p;
    if (m < 0) {
        m = m + p;
    }
    if (m >= n) {
        m = p - 1 - m;
    }
    return m;
}

// Index into the frame of padded-grid element i, or -1 where the padding is zero.
fn frame_source(fp: FrameParams, i: u32) -> i32 {
    let y = i32(i / fp.full_w) - i32(fp.top);
    let x = i32(i % fp.full_w) - i32(fp.left);
    let h = i32(fp.inner_h);
    let w = i32(fp.inner_w);
    if (fp.pad_mode == 2u) {
        return reflect_index(y, h) * w + reflect_index(x, w);
    }
    if (fp.pad_mode == 3u) {
        return clamp(y, 0, h - 1) * w + clamp(x, 0, w - 1);
    }
    if (y >= 0 && y < h && x >= 0 && x < w) {
        return y * w + x;
    }
    return -1;
}

// Padded-grid element of frame pixel j.
fn frame_position(fp: FrameParams, j: u32) -> u32 {
    let r = j / fp.inner_w + fp.top;
    let c = j % fp.inner_w + fp.left;
    return r * fp.full_w + c;
}
