//! # phasemag
//!
//! Quantitative phase-based motion magnification (PMM) on the GPU: complex steerable pyramids,
//! temporal band-pass of sub-band phase and amplification run as WGSL compute shaders on wgpu;
//! the host streams frames, tracks motion and computes the metrics that say how far magnified
//! motion can be trusted.
//!
//! ```no_run
//! use phasemag::fft::{Direction, FftEngine, Images};
//! use phasemag::gpu::{Batch, Gpu};
//!
//! let gpu = Gpu::new()?;                       // best adapter, real limits
//! let fft = FftEngine::new(&gpu);
//! let (h, w) = (500, 1000);
//! let data = gpu.buffer("image", (h * w * 8) as u64)?;  // complex f32
//! let forward = fft.bind_2d(&gpu, &data, Images::one(h, w), Direction::Forward)?;
//! let mut batch = Batch::new();
//! forward.encode(&mut batch);
//! gpu.submit(&batch);
//! let spectrum: Vec<[f32; 2]> = gpu.read(&data, 0, h * w)?;
//! # Ok::<(), phasemag::Error>(())
//! ```

pub mod bench;
pub mod denoise;
pub mod error;
pub mod fft;
pub mod frame;
pub mod gpu;
pub mod magnify;
pub mod metrics;
pub mod observe;
pub mod phase;
pub mod pyramid;
pub mod shaders;
pub mod study;
pub mod temporal;
pub mod track;
pub mod util;
pub mod video;

pub use error::{Error, Result};
pub use frame::Frame;
