//! Padding frames before the pyramid (`--pad reflect|zero|none`), cropped back on output.
//!
//! The pyramid works on the frame's discrete Fourier transform, so it sees the frame as
//! periodic: left and right (top and bottom) borders touch, and the jump between them is a
//! strong edge in every band. Magnifying its phase paints a seam along the border, and coarse
//! levels (long spatial support) smear it inwards. Padding moves the wrap away from the picture:
//!
//! * [`PadMode::Reflect`]: half-sample symmetric extension (`dcba|abcd|dcba`, OpenCV's
//!   `BORDER_REFLECT`): continuous at the frame border, so the border carries no edge of its
//!   own. Margins wider than the frame keep reflecting (period `2n`).
//! * [`PadMode::Zero`]: zeros outside (an edge at the border, but one that does not move).
//! * [`PadMode::None`]: the frame as is (the reference method).
//!
//! Padding also makes room for deeper pyramids on small frames: the coarsest band of height `ht`
//! needs a minimum side of about `2^(ht+2)` px (the reference rule `ht = floor(log2 min) − 2`).
//! The automatic margin therefore grows the frame, per axis, to `max(side + 2·16, 2^(ht+2))`
//! px (16 px is the least margin per side), then to the next FFT-friendly size; the frame sits
//! in the middle. An explicit margin (`--pad-px`) replaces the rule.

use serde::Serialize;

use super::filters::{max_height, reference_height, Depth, FilterBank, PyramidSpec};
pub use super::filters::{Pad, PadMode};
use crate::error::{Error, Result};
use crate::fft::next_fast_len;

impl FilterBank {
    /// The bank for `height × width` frames padded as `spec.pad` asks: built on the padded grid
    /// with the depth resolved against the frame itself (so `ref+2` means two octaves more than
    /// the frame's own reference rule). Without padding this is [`FilterBank::new`].
    pub fn for_frame(
        height: usize,
        width: usize,
        spec: &PyramidSpec,
    ) -> Result<(FilterBank, PadPlan)> {
        let plan = PadPlan::new(height, width, spec)?;
        if !plan.is_padded() {
            let bank = FilterBank::new(height, width, spec)?;
            let plan = PadPlan::none(height, width, bank.octaves);
            return Ok((bank, plan));
        }
        let inner = PyramidSpec {
            depth: Depth::Levels(plan.octaves.max(1)),
            ..*spec
        };
        let bank = FilterBank::new(plan.padded_height, plan.padded_width, &inner)?;
        Ok((bank, plan))
    }
}

/// Least automatic margin per side, px.
pub const MIN_MARGIN_PX: usize = 16;

/// Where the frame sits in the padded grid the pyramid works on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct PadPlan {
    /// Extension.
    pub mode: PadMode,
    /// Frame rows, px.
    pub height: usize,
    /// Frame columns, px.
    pub width: usize,
    /// Padded rows, px.
    pub padded_height: usize,
    /// Padded columns, px.
    pub padded_width: usize,
    /// Rows above the frame.
    pub top: usize,
    /// Columns left of the frame.
    pub left: usize,
    /// Pyramid height in octaves, resolved against the frame (reference rule, `+N`) or the
    /// padded grid (`max`).
    pub octaves: usize,
}

impl PadPlan {
    /// No padding.
    pub fn none(height: usize, width: usize, octaves: usize) -> PadPlan {
        PadPlan {
            mode: PadMode::None,
            height,
            width,
            padded_height: height,
            padded_width: width,
            top: 0,
            left: 0,
            octaves,
        }
    }

    /// Plan the padding of `height × width` frames for `spec`.
    pub fn new(height: usize, width: usize, spec: &PyramidSpec) -> Result<PadPlan> {
        let kk = spec.orientation_count();
        let requested = match spec.depth {
            Depth::Reference => Some(reference_height(height, width)),
            Depth::Extra(n) => Some(reference_height(height, width) + n),
            Depth::Auto if spec.pad.mode != PadMode::None => {
                Some(reference_height(height, width) + super::filters::AUTO_EXTRA_OCTAVES)
            }
            Depth::Auto => Some(FilterBank::octaves_for(height, width, spec).unwrap_or(1)),
            Depth::Levels(n) => Some(n),
            Depth::Max => None,
        };
        if spec.pad.mode == PadMode::None {
            let octaves = match requested {
                Some(n) => n,
                None => max_height(height, width, spec.kind, kk).unwrap_or(0),
            };
            return Ok(PadPlan::none(height, width, octaves));
        }
        let grow = |side: usize| -> usize {
            let target = match spec.pad.margin_px {
                Some(m) => side + 2 * m,
                None => {
                    let need = requested.map(|n| 1usize << (n + 2).min(30)).unwrap_or(0);
                    (side + 2 * MIN_MARGIN_PX).max(need)
                }
            };
            next_fast_len(target)
        };
        let (ph, pw) = (grow(height), grow(width));
        if ph.saturating_mul(pw) > (1usize << 28) {
            return Err(Error::param(
                "pad",
                format!(
                    "padding {height}×{width} px to {ph}×{pw} px is too large; \
                     give a smaller --pad-px or a shallower --depth"
                ),
            ));
        }
        let octaves = match requested {
            Some(n) => n,
            None => max_height(ph, pw, spec.kind, kk).unwrap_or(0),
        };
        Ok(PadPlan {
            mode: spec.pad.mode,
            height,
            width,
            padded_height: ph,
            padded_width: pw,
            top: (ph - height) / 2,
            left: (pw - width) / 2,
            octaves,
        })
    }

    /// True when the pyramid grid is larger than the frame.
    pub fn is_padded(&self) -> bool {
        (self.padded_height, self.padded_width) != (self.height, self.width)
    }

    /// Pad one frame on the host (the GPU does the same in `shaders/frame.wgsl`).
    pub fn pad_host(&self, frame: &[f32]) -> Vec<f32> {
        let (h, w) = (self.height as i64, self.width as i64);
        let mut out = vec![0.0f32; self.padded_height * self.padded_width];
        for r in 0..self.padded_height {
            for c in 0..self.padded_width {
                let y = r as i64 - self.top as i64;
                let x = c as i64 - self.left as i64;
                let v = match self.mode {
                    PadMode::Zero if !(0..h).contains(&y) || !(0..w).contains(&x) => 0.0,
                    PadMode::Reflect => frame[(reflect(y, h) * w + reflect(x, w)) as usize],
                    PadMode::Replicate => {
                        frame[(y.clamp(0, h - 1) * w + x.clamp(0, w - 1)) as usize]
                    }
                    _ => frame[(y * w + x) as usize],
                };
                out[r * self.padded_width + c] = v;
            }
        }
        out
    }

    /// The GPU's view of the plan (`FrameParams` fields after `n`, `grid_x`).
    pub(crate) fn gpu_fields(&self) -> [u32; 6] {
        [
            self.padded_width as u32,
            self.height as u32,
            self.width as u32,
            self.top as u32,
            self.left as u32,
            self.mode.code(),
        ]
    }
}

/// Half-sample symmetric index into `0..n` (period `2n`).
pub fn reflect(x: i64, n: i64) -> i64 {
    let p = 2 * n;
    let m = x.rem_euclid(p);
    if m >= n {
        p - 1 - m
    } else {
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pyramid::Pyramid;

    #[test]
    fn reflect_index() {
        let v: Vec<i64> = (-5..9).map(|x| reflect(x, 4)).collect();
        assert_eq!(v, vec![3, 3, 2, 1, 0, 0, 1, 2, 3, 3, 2, 1, 0, 0]);
    }

    #[test]
    fn auto_margin_makes_room() {
        let mut s = PyramidSpec::new(Pyramid::Octave);
        s.depth = Depth::Extra(2);
        s.pad = Pad {
            mode: PadMode::Reflect,
            margin_px: None,
        };
        let p = PadPlan::new(97, 131, &s).unwrap();
        assert_eq!(p.octaves, 6);
        assert!(p.padded_height >= 256 && p.padded_width >= 256);
        assert!(reference_height(p.padded_height, p.padded_width) >= 6);
        assert_eq!(p.top, (p.padded_height - 97) / 2);
        s.pad.margin_px = Some(5);
        let p = PadPlan::new(97, 131, &s).unwrap();
        assert!(p.padded_height >= 107 && p.padded_height < 120);
        let pad = p.pad_host(&(0..97 * 131).map(|i| i as f32).collect::<Vec<_>>());
        assert_eq!(pad[p.top * p.padded_width + p.left], 0.0);
        assert_eq!(pad[(p.top - 1) * p.padded_width + p.left], 0.0);
        assert_eq!(pad[p.top * p.padded_width + p.left - 2], 1.0);
    }
}
