//! Fast Fourier transforms: plans on the host ([`plan`]), execution on the GPU ([`gpu`]).
//!
//! Complex `f32`, any length: mixed-radix Stockham (radices 2, 3, 4, 5, 7, 8, 16) and
//! Bluestein for lengths with larger prime factors. Forward is unnormalised, inverse is scaled
//! by `1/N` per dimension.

pub mod codegen;
pub mod gpu;
pub mod plan;

pub use gpu::{
    AmpBuffers, Amplified, BandBuffers, BandSupport, BoundFft, Execution, FftEngine, FftLayout,
    Images, PhaseAmpBuffers, Strided,
};
pub use plan::{next_fast_len, Direction, Plan1d, Planner};
