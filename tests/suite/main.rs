//! The integration tests, one binary (one link of wgpu): GPU stages against CPU f64
//! references, the CLI end to end, the readers and writers on real recordings, the plan's model.
//! `PHASEMAG_REQUIRE_GPU=1` turns a missing GPU adapter into a failure (tests that need one skip
//! visibly otherwise).

mod common;
mod synth_frames;
mod video_common;

mod cli;
mod cli_info;
mod cpu_reference;
mod denoise_gpu;
mod denoise_shaders;
mod docs;
mod faults;
mod fft_gpu;
mod lagrangian;
mod long_stream;
mod magnify_gpu;
mod metrics;
mod modes;
mod module_graph;
mod one_sided;
mod padding;
mod pipeline;
mod plan;
mod pyramid_filters;
mod shaders;
mod shard;
mod state_f16;
mod study_plots;
mod sweep_cli;
mod temporal_filters;
mod track_centroid_klt;
mod track_phase;
mod video_cine;
mod video_ffmpeg;
mod video_fuzz;
mod video_imageseq;
mod video_photron;
mod video_streaming;
mod video_synth;
mod wgsl_math;
