// The ideal (DFT-mask) band-pass of the phase of one coefficient (algorithm.md §2), in two
// passes over the clip. Pass 1 accumulates, per kept DFT bin b, acc_b += x * bin_tw(b) with
// bin_tw(b) = exp(-2 pi i j_b t / T) for frame t; pass 2 synthesises
// scale * sum_b Re(acc_b * bin_tw(b)) with bin_tw(b) = exp(+2 pi i j_b t / T), scale = 2 / T.
// The composing module declares NBINS, `ph_params`, bin_tw and the accumulators' accessors
// acc_get (and acc_set for the analysis; phase::PhaseSpec). This file is the synthesis;
// ideal_accumulate.wgsl the analysis.
fn ideal_synth(i: u32) -> f32 {
    var y = 0.0;
    for (var b = 0u; b < NBINS; b++) {
        let w = bin_tw(b);
        let a = acc_get(b, i);
        y += a.x * w.x - a.y * w.y;
    }
    return ph_params.scale * y;
}
