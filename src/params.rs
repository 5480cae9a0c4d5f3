//! The parameters of a magnification, shared by both methods: the Eulerian engine
//! ([`crate::eulerian`]) and the Lagrangian one ([`crate::lagrangian`]) read them, and the job
//! layer above both ([`crate::magnify`]) picks the method from [`MagnifyParams::magnification`].

use serde::Serialize;

use crate::error::{Error, Result};
use crate::phase::blur::MAX_SIGMA;
use crate::phase::StatePrecision;
use crate::pyramid::PyramidSpec;
use crate::temporal::validate_band;

/// Temporal band-pass of the phase.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Temporal {
    /// Exact DFT mask over the whole clip (needs two passes over the frames).
    Ideal,
    /// Streaming causal Butterworth band-pass of prototype order `order` (`order` biquads).
    Butterworth {
        /// Prototype order N (1..=10).
        order: usize,
    },
}

/// How motion is magnified.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
#[serde(rename_all = "kebab-case", tag = "method")]
pub enum Magnification {
    /// The paper's: amplify the band-passed phase of every sub-band (the sub-band envelopes
    /// stay where they are, hence the Eq. 19 bound).
    #[default]
    Eulerian,
    /// Measure the displacement field, band-pass it, and move the content by α times the
    /// band-passed field ([`crate::lagrangian`]).
    Lagrangian(FieldSpec),
}

impl Magnification {
    /// Name on the command line and in tables.
    pub fn name(&self) -> &'static str {
        match self {
            Magnification::Eulerian => "eulerian",
            Magnification::Lagrangian(_) => "lagrangian",
        }
    }

    /// Lagrangian magnification does not use the Eulerian method's options (its field has its
    /// own octave pyramid): an error naming those `given` (as the caller's user spells them,
    /// `--sigma` or `sigma=`) when there are any, `how` being how that user chose Lagrangian
    /// (`--magnification lagrangian`). `Ok` for Eulerian magnification or when none is given.
    pub fn refuse_eulerian_options(&self, given: &[&str], how: &str) -> Result<()> {
        if matches!(self, Magnification::Eulerian) || given.is_empty() {
            return Ok(());
        }
        let one = given.len() == 1;
        Err(Error::param(
            "magnification",
            format!(
                "{} {} the Eulerian method's and not used by {how} (its field has its own \
                 octave pyramid): drop {}",
                given.join(", "),
                if one { "is" } else { "are" },
                if one { "it" } else { "them" }
            ),
        ))
    }
}

/// Everything that defines a magnification.
#[derive(Clone, Debug, Serialize)]
pub struct MagnifyParams {
    /// Magnification factors α (≥ 0); one output frame per α per input frame.
    pub alphas: Vec<f64>,
    /// Temporal pass band (f_lo, f_hi), Hz, inside (0, fps/2).
    pub band: (f64, f64),
    /// Frame rate, frames/s.
    pub fps: f64,
    /// Filter bank, orientations and depth.
    pub pyramid: PyramidSpec,
    /// Standard deviation of the amplitude-weighted phase blur, pixels of each band (0 = off).
    pub sigma: f64,
    /// Temporal filter.
    pub temporal: Temporal,
    /// Remove motion outside the band (phase = reference phase + amplified band).
    pub attenuate: bool,
    /// Frame index whose phase is the reference (default 0).
    pub reference: usize,
    /// Add the high-pass residual back unchanged (the reference method drops it).
    pub keep_highpass: bool,
    /// Device memory the ideal filter's state may take, bytes; a clip that needs more is
    /// processed in several passes over band groups, with partial frames summed on the host.
    pub state_budget_bytes: u64,
    /// Storage of the Butterworth state (f16 halves its memory and traffic).
    pub state_precision: StatePrecision,
    /// Eulerian (phase, the paper's) or Lagrangian (displacement field) magnification.
    pub magnification: Magnification,
}

impl MagnifyParams {
    /// Table 1-like defaults: α = 10, half-octave, ideal.
    pub fn new(alpha: f64, band: (f64, f64), fps: f64) -> MagnifyParams {
        MagnifyParams {
            alphas: vec![alpha],
            band,
            fps,
            pyramid: PyramidSpec::new(crate::pyramid::Pyramid::HalfOctave),
            sigma: 0.0,
            temporal: Temporal::Ideal,
            attenuate: false,
            reference: 0,
            keep_highpass: false,
            state_budget_bytes: 2 << 30,
            state_precision: StatePrecision::F32,
            magnification: Magnification::Eulerian,
        }
    }

    /// [`MagnifyParams::new`] without a frame rate: the recording gives it
    /// ([`crate::magnify::driver::magnify_recording`]).
    pub fn for_recording(alpha: f64, band: (f64, f64)) -> MagnifyParams {
        MagnifyParams::new(alpha, band, f64::NAN)
    }

    /// Check every parameter; the error names the option and its valid range.
    pub fn validate(&self) -> Result<()> {
        if self.alphas.is_empty() {
            return Err(Error::param(
                "alpha",
                "give at least one magnification factor",
            ));
        }
        for &a in &self.alphas {
            if !(a.is_finite() && a >= 0.0) {
                return Err(Error::param(
                    "alpha",
                    format!("magnification factor must be a finite number ≥ 0, got {a}"),
                ));
            }
        }
        validate_band(self.fps, self.band.0, self.band.1)?;
        if !(self.sigma.is_finite() && (0.0..=MAX_SIGMA).contains(&self.sigma)) {
            return Err(Error::param(
                "sigma",
                format!(
                    "blur sigma must be 0 to {MAX_SIGMA} pixels, got {}",
                    self.sigma
                ),
            ));
        }
        if let Some(k) = self.pyramid.orientations {
            if !(2..=16).contains(&k) {
                return Err(Error::param(
                    "orientations",
                    format!("must be 2..16, got {k}"),
                ));
            }
        }
        if let Temporal::Butterworth { order } = self.temporal {
            if !(1..=10).contains(&order) {
                return Err(Error::param("order", format!("must be 1..10, got {order}")));
            }
        }
        if let Magnification::Lagrangian(spec) = &self.magnification {
            spec.validate()?;
        }
        if self.state_precision == StatePrecision::F16 && self.temporal == Temporal::Ideal {
            return Err(Error::param(
                "state-precision",
                "f16 state is for the streaming Butterworth filter (the ideal filter's DFT \
                 accumulators need f32); use --temporal butterworth or --state-precision f32",
            ));
        }
        Ok(())
    }
}

/// How the displacement field is sampled.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct FieldSpec {
    /// Grid step between field nodes, frame px (1 = every pixel).
    pub step_px: usize,
    /// Half-width of each node's measurement window, frame px.
    pub radius_px: f64,
}

impl Default for FieldSpec {
    fn default() -> Self {
        FieldSpec {
            step_px: 8,
            radius_px: 16.0,
        }
    }
}

impl FieldSpec {
    /// Check the spec; the error names the option.
    pub fn validate(&self) -> Result<()> {
        if !(1..=64).contains(&self.step_px) {
            return Err(Error::param(
                "field-step",
                format!("must be 1 to 64 px, got {}", self.step_px),
            ));
        }
        if !(self.radius_px.is_finite() && (2.0..=64.0).contains(&self.radius_px)) {
            return Err(Error::param(
                "field-radius",
                format!("must be 2 to 64 px, got {}", self.radius_px),
            ));
        }
        Ok(())
    }
}
