//! # phasemag
//!
//! Quantitative phase-based motion magnification (PMM) on the GPU: complex steerable pyramids,
//! temporal band-pass of sub-band phase and amplification run as WGSL compute shaders on wgpu;
//! the host streams frames, tracks motion and computes the metrics that say how far magnified
//! motion can be trusted.
//!
//! Magnify a recording in one call (here a small synthetic clip; any directory of frames,
//! Photron `.cih/.cihx`, Phantom `.cine` or video file works the same):
//!
//! ```
//! use phasemag::magnify::driver::{magnify_recording, MagnifyJob};
//! use phasemag::magnify::{MagnifyParams, Temporal};
//! # let dir = tempfile::tempdir().unwrap();
//! # let clip = dir.path().join("clip");
//! # let small = phasemag::video::synth::SynthParams { width: 96, height: 64, box_size: 24.0, frames: 12, ..Default::default() };
//! # phasemag::video::synth::write_synth(&clip, &small)?;
//! # let out = dir.path().join("magnified");
//! let gpu = phasemag::gpu::Gpu::new()?;                 // the best adapter, its real limits
//! let mut params = MagnifyParams::new(10.0, (4.0, 6.0), 125.0); // α, band in Hz, frames/s
//! params.temporal = Temporal::Butterworth { order: 2 };  // streaming, constant memory
//! let job = MagnifyJob::new(params);
//! let limits = phasemag::video::Limits::default();
//! let quiet = phasemag::observe::Quiet;
//! let report = magnify_recording(&gpu, &clip, &out, None, &job, &limits, &quiet)?;
//! assert_eq!(report.frames, 12);                         // 16-bit PNG frames in `out`
//! # Ok::<(), phasemag::Error>(())
//! ```
//!
//! The pieces are there to drive frame by frame ([`magnify::Magnifier`]: push frames in, take
//! magnified frames out), to track motion ([`track`]), to measure it against the truth
//! ([`metrics`]), and to run the whole α-sweep study ([`study`]).

pub mod bench;
pub mod colour;
pub mod denoise;
pub mod error;
pub mod eulerian;
pub mod fft;
pub mod field;
pub mod frame;
pub mod gpu;
pub mod html;
pub mod lagrangian;
pub mod magnify;
pub mod metrics;
pub mod modes;
pub mod observe;
pub mod params;
pub mod phase;
pub mod plots;
pub mod pyramid;
pub mod shaders;
pub mod study;
pub mod temporal;
pub mod track;
pub mod util;
pub mod video;

pub use error::{Error, Result};
pub use frame::Frame;
