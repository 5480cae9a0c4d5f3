//! The α-sweep study: set it up and run it in one call ([`setup::run_study`]), or run the sweep
//! over a frame source ([`sweep`]) and write its report ([`report`]) with plots
//! ([`crate::plots`], also at its old path `study::plots`).
pub mod report;
pub mod setup;
pub mod sweep;

pub use crate::plots;
pub use setup::{run_study, StudyConfig, StudyInput, StudyOutcome, TruthSpec};
