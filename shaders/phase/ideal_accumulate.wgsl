// The ideal filter's analysis (pass 1; see ideal.wgsl): acc_b += x * bin_tw(b) for every kept
// bin b of coefficient i.
fn ideal_accumulate(x: f32, i: u32) {
    for (var b = 0u; b < NBINS; b++) {
        acc_set(b, i, acc_get(b, i) + x * bin_tw(b));
    }
}

