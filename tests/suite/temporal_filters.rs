//! Temporal filters: documented Butterworth phase lag, ideal kernel properties.
use phasemag::temporal::{ideal_bandpass, ideal_bandpass_kernel, Butterworth};
use proptest::prelude::*;

/// The Table 1 setting (4-6 Hz at 125 fps): phase at the motion frequency, group delay at f_c,
/// settling time. Zero phase and unit gain at f_c = the pre-warped geometric centre.
#[test]
fn butterworth_phase_lag_table() {
    let (fs, lo, hi) = (125.0, 4.0, 6.0);
    for order in 1..=4 {
        let f = Butterworth::bandpass(order, fs, lo, hi).unwrap();
        let fc = f.centre_frequency();
        eprintln!(
            "N={order}: f_c {fc:.5} Hz (sqrt(lo·hi) {:.5}), |H(f_c)| {:.12}, phase(f_c) {:+.1e} rad, \
             |H(5 Hz)| {:.5}, phase(5 Hz) {:+.5} rad, group delay(f_c) {:.4} s = {:.2} frames, settling 1% {:.3} s",
            (lo * hi).sqrt(),
            f.magnitude_at(fc),
            f.phase_at(fc),
            f.magnitude_at(5.0),
            f.phase_at(5.0),
            f.group_delay_at(fc),
            f.group_delay_at(fc) * fs,
            f.settling_time(0.01),
        );
        assert!(f.phase_at(fc).abs() < 1e-12 && (f.magnitude_at(fc) - 1.0).abs() < 1e-12);
        assert!((fc - 4.901_05).abs() < 1e-5);
        let g = (lo * hi).sqrt();
        eprintln!(
            "     at sqrt(lo·hi): |H| - 1 = {:+.1e}, phase {:+.5} rad",
            f.magnitude_at(g) - 1.0,
            f.phase_at(g)
        );
        // Above f_c the output lags (negative phase).
        assert!(f.phase_at(5.0) < 0.0);
    }
    // Order-2 values pinned (scipy gives the same response, see the unit tests).
    let f = Butterworth::bandpass(2, fs, lo, hi).unwrap();
    assert!(
        (f.phase_at(5.0) - (-0.138_447_525_750_478_97f64).atan2(0.990_323_385_033_919)).abs()
            < 1e-9
    );
    assert!((f.group_delay_at(f.centre_frequency()) * fs - 28.12).abs() < 0.05);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]
    #[test]
    fn ideal_kernel_applies_the_dft_mask(t in 8usize..64, lo_frac in 0.05f64..0.4, width in 0.05f64..0.5, seed in 0u64..1000) {
        let fs = 30.0;
        let f_lo = lo_frac * fs / 2.0;
        let f_hi = (f_lo + width * fs / 2.0).min(0.49 * fs);
        prop_assume!(f_hi > f_lo);
        let x: Vec<f64> = (0..t).map(|i| (((i as u64 + 1) * (seed + 7919)) % 97) as f64 / 48.0 - 1.0).collect();
        match ideal_bandpass_kernel(t, fs, f_lo, f_hi) {
            Err(_) => prop_assert!(ideal_bandpass(&x, fs, f_lo, f_hi).is_err()),
            Ok(k) => {
                let y = ideal_bandpass(&x, fs, f_lo, f_hi).unwrap();
                for i in 0..t {
                    let v: f64 = (0..t).map(|s| k[(i + t - s) % t] * x[s]).sum();
                    prop_assert!((v - y[i]).abs() < 1e-11);
                }
            }
        }
    }
}
