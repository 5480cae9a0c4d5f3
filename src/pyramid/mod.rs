//! Complex steerable pyramid (frequency domain): filter design (pure f64, [`filters`]) and the
//! GPU build / collapse ([`gpu`]).
pub mod filters;
pub mod gpu;
pub mod pad;

pub use filters::{BandFilter, BandLowpass, Crop, Crops, Depth, FilterBank, Pyramid, PyramidSpec};
pub use gpu::GpuPyramid;
pub use pad::{Pad, PadMode, PadPlan};
