//! Fast Fourier transforms: plans on the host ([`plan`], [`transform`]), kernels
//! ([`wgsl`], [`codegen`]) and execution on the GPU ([`gpu`]).
//!
//! Complex `f32`, any length: mixed-radix Stockham passes of generated butterflies (prime
//! factors 2, 3, 5, 7) and Bluestein for lengths with larger prime factors. Forward is
//! unnormalised, inverse is scaled by `1/N` per dimension. Callers fuse their own pre- and
//! post-processing into a transform through load and store hooks (WGSL functions with named
//! bindings, like cuFFT's callbacks); this module knows nothing of what they compute.

pub mod codegen;
pub mod gpu;
pub mod plan;
pub mod transform;
pub mod wgsl;

pub use gpu::{BoundFft, FftEngine, FftLayout, Hook, Images, TransformIo};
pub use plan::{next_fast_len, Direction, Plan1d, Planner};
pub use transform::{
    Execution, FftConfig, HookTraffic, LoadSpec, PassTuning, Skip, StoreSpec, Strided,
    TransformPlan, TransformSpec,
};
pub use wgsl::HookCode;
