//! Magnification as a job: the layer above both methods. [`driver`] streams a recording
//! through the method [`MagnifyParams::magnification`] names: the Eulerian engine
//! ([`crate::eulerian`]: [`Magnifier`], its pure [`plan`]) or the Lagrangian one
//! ([`crate::lagrangian`]). Both read the shared parameters ([`crate::params`]), which neither
//! imports from the other.
//!
//! The paths of earlier releases stay: `magnify::MagnifyParams`, `magnify::Magnifier`,
//! `magnify::plan`, `magnify::colour` are re-exports.

pub mod driver;

pub use crate::colour;
pub use crate::eulerian::plan;
pub use crate::eulerian::{
    Dataflow, EngineConfig, Magnifier, MagnifyPlan, MemoryEstimate, StatePrecision, TrafficModel,
    FRAMES_IN_FLIGHT, MAX_SIGMA,
};
pub use crate::params::{FieldSpec, Magnification, MagnifyParams, Temporal};
