//! The GPU engine: the only module that names `wgpu`.
//!
//! Everything else talks to the GPU through this small API:
//! * [`Gpu`]: adapter selection, device with the adapter's real limits, uploads and readbacks;
//! * [`GpuBuffer`]: a storage buffer of `f32`/`u32`/`vec2<f32>` data;
//! * [`Kernel`]: one compute pipeline built from composed WGSL (see [`crate::shaders`]);
//! * [`Bindings`]: buffers bound to a kernel, created once and reused every frame;
//! * [`Batch`]: a list of dispatches and copies recorded into one submission, grouped into named
//!   stages that are timed with GPU timestamp queries where the adapter offers them.
//!
//! Adapter selection: all adapters of the backends in `WGPU_BACKEND` (default: the primary
//! backends Vulkan, Metal, DX12; `WGPU_BACKEND=gl` adds OpenGL) are ranked
//! discrete > integrated > virtual > CPU (lavapipe) > other; `WGPU_ADAPTER_NAME` picks the first
//! adapter whose name contains the given text (case-insensitive) and is an error if none does.

use std::cell::RefCell;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{mpsc, Arc, Mutex, OnceLock};

use serde::Serialize;

use crate::error::{Error, Result};

pub mod limits;
mod reflect;

pub use limits::{AdapterClass, DeviceLimits};
pub use reflect::check_bindings;

/// How a [`Gpu`] is opened and run: the caller's choices (the library reads no environment
/// variable for these; adapter selection keeps `WGPU_BACKEND` / `WGPU_ADAPTER_NAME`).
#[derive(Clone, Debug, Default)]
pub struct GpuOptions {
    /// Time every dispatch as its own stage named after its kernel (profiling; one compute
    /// pass per dispatch, which itself costs time).
    pub time_dispatches: bool,
    /// Check every kernel's bindings by naga reflection when it is built (see
    /// [`check_bindings`]); tests turn this on.
    pub validate_kernels: bool,
    /// A directory to keep compiled pipelines in (one file per adapter and driver, loaded
    /// when the `Gpu` opens, written by [`Gpu::save_pipeline_cache`]), where the adapter
    /// supports pipeline caches (Vulkan). See [`GpuOptions::user_cache_dir`].
    pub pipeline_cache: Option<PathBuf>,
}

impl GpuOptions {
    /// The user's cache directory for phasemag: `$XDG_CACHE_HOME/phasemag`, else
    /// `~/.cache/phasemag`.
    pub fn user_cache_dir() -> Option<PathBuf> {
        std::env::var_os("XDG_CACHE_HOME")
            .map(PathBuf::from)
            .filter(|p| p.is_absolute())
            .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
            .map(|d| d.join("phasemag"))
    }
}

/// One binding of a kernel: its WGSL name and type, and how the kernel uses it. Kernels are
/// built from a source without binding declarations and a list of these; the declarations are
/// generated, numbered in list order, and bindings are made by name ([`Gpu::bind_named`]).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct BindingDecl {
    /// WGSL variable name.
    pub name: String,
    /// WGSL store type, e.g. `array<vec2<f32>>` or `FftLayout`.
    pub ty: String,
    /// Address space and access.
    pub access: Access,
}

impl BindingDecl {
    /// A binding named `name` of WGSL type `ty` with `access`.
    pub fn new(name: impl Into<String>, ty: impl Into<String>, access: Access) -> BindingDecl {
        BindingDecl {
            name: name.into(),
            ty: ty.into(),
            access,
        }
    }

    /// The WGSL declaration at `binding` of group 0.
    pub fn wgsl(&self, binding: usize) -> String {
        let space = match self.access {
            Access::Read => "storage, read",
            Access::ReadWrite => "storage, read_write",
            Access::Uniform => "uniform",
        };
        format!(
            "@group(0) @binding({binding}) var<{space}> {}: {};\n",
            self.name, self.ty
        )
    }
}

/// A compute kernel's WGSL (entry point `main`, no binding declarations) and its bindings.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct KernelSource {
    /// Label for errors and timing.
    pub label: String,
    /// Everything but the binding declarations.
    pub body: String,
    /// The bindings, in binding order.
    pub bindings: Vec<BindingDecl>,
}

impl KernelSource {
    /// The whole module: generated binding declarations, then the body.
    pub fn wgsl(&self) -> String {
        let mut s = String::new();
        for (i, b) in self.bindings.iter().enumerate() {
            s.push_str(&b.wgsl(i));
        }
        s.push_str(&self.body);
        s
    }
}

/// Bytes a dispatch reads and writes in device memory (the traffic model's unit).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Traffic {
    /// Bytes read.
    pub read: u64,
    /// Bytes written.
    pub written: u64,
}

impl Traffic {
    /// Read and written bytes together.
    pub fn total(&self) -> u64 {
        self.read + self.written
    }
}

impl std::ops::Add for Traffic {
    type Output = Traffic;
    fn add(self, o: Traffic) -> Traffic {
        Traffic {
            read: self.read + o.read,
            written: self.written + o.written,
        }
    }
}

impl std::ops::AddAssign for Traffic {
    fn add_assign(&mut self, o: Traffic) {
        *self = *self + o;
    }
}

/// What one stage of a [`Batch`] records: dispatches and their declared traffic.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize)]
pub struct StageTraffic {
    /// Stage name.
    pub stage: String,
    /// Dispatches recorded.
    pub dispatches: usize,
    /// Bytes read and written, as declared by whoever recorded the dispatches.
    pub traffic: Traffic,
}

/// What `phasemag info` prints: the adapter and the limits we run under.
#[derive(Clone, Debug, Serialize)]
pub struct AdapterSummary {
    /// Adapter name as the driver reports it.
    pub adapter: String,
    /// Backend (vulkan, metal, dx12, gl).
    pub backend: String,
    /// discrete, integrated, virtual, cpu or other.
    pub device_type: String,
    /// Driver name and version information.
    pub driver: String,
    /// Largest buffer the device accepts, bytes.
    pub max_buffer_size: u64,
    /// Largest storage-buffer binding, bytes.
    pub max_storage_buffer_binding_size: u64,
    /// Workgroup (shared) memory per workgroup, bytes.
    pub max_compute_workgroup_storage_size: u32,
    /// Largest workgroup, invocations.
    pub max_compute_invocations_per_workgroup: u32,
    /// Largest dispatch per dimension, workgroups.
    pub max_compute_workgroups_per_dimension: u32,
    /// Whether GPU timestamp queries are available for per-stage timing.
    pub timestamps: bool,
    /// Whether the adapter supports `f16` in shaders.
    pub shader_f16: bool,
    /// Whether compiled pipelines can be cached across runs.
    pub pipeline_cache: bool,
}

impl std::fmt::Display for AdapterSummary {
    /// What `phasemag info` prints.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(f, "adapter:      {}", self.adapter)?;
        writeln!(f, "backend:      {}", self.backend)?;
        writeln!(f, "device type:  {}", self.device_type)?;
        writeln!(f, "driver:       {}", self.driver)?;
        writeln!(f, "max buffer:   {} bytes", self.max_buffer_size)?;
        writeln!(
            f,
            "max storage binding: {} bytes",
            self.max_storage_buffer_binding_size
        )?;
        writeln!(
            f,
            "workgroup memory:    {} bytes",
            self.max_compute_workgroup_storage_size
        )?;
        writeln!(
            f,
            "workgroup invocations: {}",
            self.max_compute_invocations_per_workgroup
        )?;
        writeln!(f, "timestamps:   {}", self.timestamps)?;
        writeln!(f, "shader f16:   {}", self.shader_f16)?;
        write!(f, "pipeline cache: {}", self.pipeline_cache)
    }
}

/// How a kernel accesses a binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Access {
    /// `var<storage, read>`
    Read,
    /// `var<storage, read_write>`
    ReadWrite,
    /// `var<uniform>`
    Uniform,
}

/// A device buffer usable as storage (or uniform), copy source and copy destination.
/// Cloning is cheap and refers to the same device memory.
#[derive(Clone, Debug)]
pub struct GpuBuffer {
    buffer: wgpu::Buffer,
    size: u64,
    _held: Arc<Held>,
}

/// Bytes of the buffers a [`Gpu`] has created and not yet released (see
/// [`Gpu::buffer_bytes`]).
#[derive(Debug, Default)]
struct Ledger {
    live: AtomicU64,
    peak: AtomicU64,
}

impl Ledger {
    fn hold(self: &Arc<Self>, bytes: u64) -> Arc<Held> {
        let now = self.live.fetch_add(bytes, Ordering::Relaxed) + bytes;
        self.peak.fetch_max(now, Ordering::Relaxed);
        Arc::new(Held {
            bytes,
            ledger: Arc::clone(self),
        })
    }
}

/// One buffer's entry in the [`Ledger`], released when the last clone of the buffer goes.
#[derive(Debug)]
struct Held {
    bytes: u64,
    ledger: Arc<Ledger>,
}

impl Drop for Held {
    fn drop(&mut self) {
        self.ledger.live.fetch_sub(self.bytes, Ordering::Relaxed);
    }
}

/// Device memory in buffers created through one [`Gpu`] (storage, uniform, staging and
/// timestamp buffers), bytes. Pipelines, bind groups and the driver's own allocations are not
/// included.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct BufferBytes {
    /// Held now.
    pub live: u64,
    /// The most held at once since the `Gpu` was created.
    pub peak: u64,
}

impl GpuBuffer {
    /// Size in bytes.
    pub fn size(&self) -> u64 {
        self.size
    }
}

/// A kernel's compute pipeline: built, or being built on the build pool
/// ([`Gpu::parallel_builds`]); the error text where the driver refused it.
type PipelineSlot = Arc<OnceLock<std::result::Result<wgpu::ComputePipeline, String>>>;

/// A pipeline build handed to the build pool.
type BuildJob = Box<dyn FnOnce() + Send>;

/// A kernel whose pipeline is on the build pool: label, pipeline, cache key.
type Deferred = (String, PipelineSlot, Option<KernelSource>);

thread_local! {
    /// The kernels whose pipelines this thread's open [`Gpu::parallel_builds`] handed to the
    /// build pool; `None` outside one.
    static DEFERRED: RefCell<Option<Vec<Deferred>>> = const { RefCell::new(None) };
}

/// One compute pipeline and the layout of its bindings.
#[derive(Debug)]
pub struct Kernel {
    label: String,
    pipeline: PipelineSlot,
    layout: wgpu::BindGroupLayout,
    accesses: Vec<Access>,
    /// Binding names (kernels built from a [`KernelSource`]; empty for positional ones).
    names: Vec<String>,
}

impl Kernel {
    /// The label given at creation.
    pub fn label(&self) -> &str {
        &self.label
    }

    /// Binding names, in binding order (kernels built from a [`KernelSource`]).
    pub fn binding_names(&self) -> &[String] {
        &self.names
    }
}

/// A binding of buffers (whole or sub-ranges) to a kernel's slots; create once, reuse.
#[derive(Debug)]
pub struct Bindings {
    group: wgpu::BindGroup,
}

/// A buffer or a byte range of one, to bind to a kernel slot.
#[derive(Clone, Copy, Debug)]
pub struct Slice<'a> {
    buffer: &'a GpuBuffer,
    offset: u64,
    size: Option<u64>,
}

impl<'a> From<&'a GpuBuffer> for Slice<'a> {
    fn from(buffer: &'a GpuBuffer) -> Self {
        Slice {
            buffer,
            offset: 0,
            size: None,
        }
    }
}

impl GpuBuffer {
    /// The byte range `[offset, offset + size)` of this buffer, for binding.
    pub fn slice(&self, offset: u64, size: u64) -> Slice<'_> {
        Slice {
            buffer: self,
            offset,
            size: Some(size),
        }
    }
}

/// A queue submission, to wait for just that one ([`Gpu::read_downloads_of`]).
#[derive(Debug, Clone)]
pub struct Submission(wgpu::SubmissionIndex);

/// A host-readable staging buffer that a [`Batch`] copies results into, so several results
/// come back with one wait ([`Gpu::read_downloads`]).
#[derive(Debug)]
pub struct Download {
    buffer: wgpu::Buffer,
    size: u64,
    _held: Arc<Held>,
}

enum Op<'a> {
    Stage(String),
    Download {
        src: &'a GpuBuffer,
        dst: &'a Download,
    },
    Dispatch {
        kernel: &'a Kernel,
        bindings: &'a Bindings,
        groups: [u32; 3],
        traffic: Traffic,
    },
    Copy {
        src: &'a GpuBuffer,
        src_offset: u64,
        dst: &'a GpuBuffer,
        dst_offset: u64,
        size: u64,
    },
}

/// Work recorded for one submission: dispatches and copies in order, grouped into stages.
///
/// Consecutive dispatches of a stage share one compute pass; wgpu inserts the storage barriers
/// between them. A stage is timed as a whole when the adapter has timestamp queries.
#[derive(Default)]
pub struct Batch<'a> {
    ops: Vec<Op<'a>>,
}

impl<'a> Batch<'a> {
    /// An empty batch.
    pub fn new() -> Self {
        Batch { ops: Vec::new() }
    }

    /// Start a named stage (for timing); dispatches until the next stage belong to it.
    pub fn stage(&mut self, name: impl Into<String>) -> &mut Self {
        self.ops.push(Op::Stage(name.into()));
        self
    }

    /// Dispatch `groups` workgroups of `kernel` with `bindings` (no declared traffic).
    pub fn dispatch(
        &mut self,
        kernel: &'a Kernel,
        bindings: &'a Bindings,
        groups: [u32; 3],
    ) -> &mut Self {
        self.dispatch_traffic(kernel, bindings, groups, Traffic::default())
    }

    /// [`Batch::dispatch`] with the bytes it moves, for [`Batch::traffic`].
    pub fn dispatch_traffic(
        &mut self,
        kernel: &'a Kernel,
        bindings: &'a Bindings,
        groups: [u32; 3],
        traffic: Traffic,
    ) -> &mut Self {
        self.ops.push(Op::Dispatch {
            kernel,
            bindings,
            groups,
            traffic,
        });
        self
    }

    /// Dispatches and declared traffic per stage, in recording order (dispatches before the
    /// first stage marker are in a stage named `unnamed`; stages of the same name are merged).
    pub fn traffic(&self) -> Vec<StageTraffic> {
        let mut out: Vec<StageTraffic> = Vec::new();
        let mut cur = "unnamed".to_string();
        for op in &self.ops {
            match op {
                Op::Stage(n) => cur = n.clone(),
                Op::Dispatch { traffic, .. } => {
                    let i = match out.iter().position(|s| s.stage == cur) {
                        Some(i) => i,
                        None => {
                            out.push(StageTraffic {
                                stage: cur.clone(),
                                ..Default::default()
                            });
                            out.len() - 1
                        }
                    };
                    out[i].dispatches += 1;
                    out[i].traffic += *traffic;
                }
                _ => {}
            }
        }
        out
    }

    /// Copy `size` bytes between buffers (offsets and size multiples of 4).
    pub fn copy(
        &mut self,
        src: &'a GpuBuffer,
        src_offset: u64,
        dst: &'a GpuBuffer,
        dst_offset: u64,
        size: u64,
    ) -> &mut Self {
        self.ops.push(Op::Copy {
            src,
            src_offset,
            dst,
            dst_offset,
            size,
        });
        self
    }

    /// Copy the start of `src` into the staging buffer `dst` (as many bytes as `dst` holds).
    pub fn download(&mut self, src: &'a GpuBuffer, dst: &'a Download) -> &mut Self {
        self.ops.push(Op::Download { src, dst });
        self
    }

    /// Append all of `other`'s work.
    pub fn extend(&mut self, other: Batch<'a>) -> &mut Self {
        self.ops.extend(other.ops);
        self
    }

    /// Number of dispatches recorded.
    pub fn dispatch_count(&self) -> usize {
        self.ops
            .iter()
            .filter(|o| matches!(o, Op::Dispatch { .. }))
            .count()
    }
}

/// GPU time of one stage, milliseconds.
#[derive(Clone, Debug, Serialize)]
pub struct StageTime {
    /// Stage name.
    pub stage: String,
    /// GPU time from the stage's first to its last dispatch, ms.
    pub ms: f64,
}

const MAX_TIMED_STAGES: u32 = 128;

struct Timer {
    queries: wgpu::QuerySet,
    resolve: wgpu::Buffer,
    readback: wgpu::Buffer,
    period_ns: f64,
    /// The ledger's entry for `resolve` and `readback`.
    _held: Arc<Held>,
}

/// The GPU: adapter, device, queue and a reusable readback staging buffer.
pub struct Gpu {
    adapter: wgpu::Adapter,
    device: wgpu::Device,
    queue: wgpu::Queue,
    summary: AdapterSummary,
    class: AdapterClass,
    limits: wgpu::Limits,
    staging: Mutex<Option<(wgpu::Buffer, Arc<Held>)>>,
    timer: Option<Timer>,
    ledger: Arc<Ledger>,
    options: GpuOptions,
    kernels: Mutex<HashMap<KernelSource, Arc<Kernel>>>,
    pipeline_cache: Option<wgpu::PipelineCache>,
    /// Kernels built and the seconds spent building them (pipeline set-up; summed over the
    /// build pool's threads).
    built: Arc<Mutex<(usize, f64)>>,
    /// The build pool's queue (threads started at the first [`Gpu::parallel_builds`]).
    pool: OnceLock<Option<mpsc::Sender<BuildJob>>>,
}

impl std::fmt::Debug for Gpu {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gpu")
            .field("summary", &self.summary)
            .finish()
    }
}

fn device_type_name(t: wgpu::DeviceType) -> &'static str {
    match t {
        wgpu::DeviceType::DiscreteGpu => "discrete",
        wgpu::DeviceType::IntegratedGpu => "integrated",
        wgpu::DeviceType::VirtualGpu => "virtual",
        wgpu::DeviceType::Cpu => "cpu",
        wgpu::DeviceType::Other => "other",
    }
}

fn device_rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// The hint printed when no adapter is found.
pub const INSTALL_HINT: &str = "install a Vulkan driver; on Debian/Ubuntu the software one is \
     `apt-get install -y mesa-vulkan-drivers libvulkan1` (make demo / make test do this)";

impl Gpu {
    /// Pick the best adapter (see the module docs) and open a device with its real limits.
    pub fn new() -> Result<Gpu> {
        Self::with_options(GpuOptions::default())
    }

    /// [`Gpu::new`] with the caller's options.
    pub fn with_options(options: GpuOptions) -> Result<Gpu> {
        pollster::block_on(Self::new_async(options))
    }

    async fn new_async(options: GpuOptions) -> Result<Gpu> {
        let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
        desc.backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::PRIMARY);
        desc.flags = wgpu::InstanceFlags::empty();
        let desc_backends = desc.backends;
        let instance = wgpu::Instance::new(desc);
        let mut adapters = instance.enumerate_adapters(desc_backends).await;
        if adapters.is_empty() {
            return Err(Error::NoAdapter {
                reason: format!("wgpu found no adapter; {INSTALL_HINT}"),
            });
        }
        adapters.sort_by_key(|a| device_rank(a.get_info().device_type));
        let adapter = match std::env::var("WGPU_ADAPTER_NAME") {
            Ok(want) if !want.is_empty() => {
                let want_lc = want.to_lowercase();
                let names: Vec<String> = adapters.iter().map(|a| a.get_info().name).collect();
                match adapters
                    .into_iter()
                    .find(|a| a.get_info().name.to_lowercase().contains(&want_lc))
                {
                    Some(a) => a,
                    None => {
                        return Err(Error::NoAdapter {
                            reason: format!(
                                "WGPU_ADAPTER_NAME={want:?} matches none of the adapters found \
                                 ({}); unset it or pick one of those names",
                                names.join(", ")
                            ),
                        })
                    }
                }
            }
            _ => adapters.remove(0),
        };
        let info = adapter.get_info();
        let limits = adapter.limits();
        let mut wanted = wgpu::Features::TIMESTAMP_QUERY | wgpu::Features::SHADER_F16;
        if options.pipeline_cache.is_some() {
            wanted |= wgpu::Features::PIPELINE_CACHE;
        }
        let features = adapter.features() & wanted;
        let (device, queue) = adapter
            .request_device(&wgpu::DeviceDescriptor {
                label: Some("phasemag"),
                required_features: features,
                required_limits: limits.clone(),
                ..Default::default()
            })
            .await
            .map_err(|e| Error::gpu(format!("could not open device on {}: {e}", info.name)))?;
        let timestamps = features.contains(wgpu::Features::TIMESTAMP_QUERY);
        let summary = AdapterSummary {
            adapter: info.name.clone(),
            backend: info.backend.to_string(),
            device_type: device_type_name(info.device_type).to_string(),
            driver: format!("{} {}", info.driver, info.driver_info)
                .trim()
                .to_string(),
            max_buffer_size: limits.max_buffer_size,
            max_storage_buffer_binding_size: limits.max_storage_buffer_binding_size,
            max_compute_workgroup_storage_size: limits.max_compute_workgroup_storage_size,
            max_compute_invocations_per_workgroup: limits.max_compute_invocations_per_workgroup,
            max_compute_workgroups_per_dimension: limits.max_compute_workgroups_per_dimension,
            timestamps,
            shader_f16: features.contains(wgpu::Features::SHADER_F16),
            pipeline_cache: adapter.features().contains(wgpu::Features::PIPELINE_CACHE),
        };
        let class = if info.device_type == wgpu::DeviceType::Cpu {
            AdapterClass::Cpu
        } else {
            AdapterClass::Gpu
        };
        let ledger = Arc::new(Ledger::default());
        let timer = timestamps.then(|| {
            let queries = device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("stage timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: 2 * MAX_TIMED_STAGES,
            });
            let bytes = 16 * MAX_TIMED_STAGES as u64;
            let resolve = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamp resolve"),
                size: bytes,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let readback = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamp readback"),
                size: bytes,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            Timer {
                queries,
                resolve,
                readback,
                _held: ledger.hold(2 * bytes),
                period_ns: queue.get_timestamp_period() as f64,
            }
        });
        let mut options = options;
        options.pipeline_cache = options
            .pipeline_cache
            .take()
            .and_then(|dir| wgpu::util::pipeline_cache_key(&info).map(|k| dir.join(k)));
        let pipeline_cache = match &options.pipeline_cache {
            Some(path) if features.contains(wgpu::Features::PIPELINE_CACHE) => {
                let data = std::fs::read(path).ok();
                // SAFETY: `fallback: true` makes wgpu discard data it cannot use (another
                // driver or version) instead of trusting it.
                Some(unsafe {
                    device.create_pipeline_cache(&wgpu::PipelineCacheDescriptor {
                        label: Some("phasemag pipelines"),
                        data: data.as_deref(),
                        fallback: true,
                    })
                })
            }
            _ => None,
        };
        Ok(Gpu {
            adapter,
            device,
            queue,
            summary,
            class,
            limits,
            staging: Mutex::new(None),
            timer,
            ledger,
            options,
            kernels: Mutex::new(HashMap::new()),
            pipeline_cache,
            built: Arc::new(Mutex::new((0, 0.0))),
            pool: OnceLock::new(),
        })
    }

    /// The options this `Gpu` was opened with.
    pub fn options(&self) -> &GpuOptions {
        &self.options
    }

    /// The limits plans are made against.
    pub fn limits(&self) -> DeviceLimits {
        let l = &self.limits;
        DeviceLimits {
            class: self.class,
            max_buffer: l.max_buffer_size,
            max_storage_binding: l.max_storage_buffer_binding_size,
            max_uniform_binding: l.max_uniform_buffer_binding_size,
            workgroup_storage: l.max_compute_workgroup_storage_size,
            max_invocations: l.max_compute_invocations_per_workgroup,
            max_workgroup_x: l.max_compute_workgroup_size_x,
            max_groups_per_dim: l.max_compute_workgroups_per_dimension,
            max_storage_buffers: l.max_storage_buffers_per_shader_stage,
            max_uniform_buffers: l.max_uniform_buffers_per_shader_stage,
            storage_offset_alignment: l.min_storage_buffer_offset_alignment,
        }
    }

    /// Whether compiled pipelines are kept in a cache ([`GpuOptions::pipeline_cache`] given
    /// and supported by the adapter).
    pub fn has_pipeline_cache(&self) -> bool {
        self.pipeline_cache.is_some()
    }

    /// Write the pipeline cache to [`GpuOptions::pipeline_cache`] (through a temporary file
    /// renamed into place, so a reader never sees half a cache). Nothing to do without one.
    pub fn save_pipeline_cache(&self) -> Result<()> {
        let (Some(cache), Some(path)) = (&self.pipeline_cache, &self.options.pipeline_cache) else {
            return Ok(());
        };
        let Some(data) = cache.get_data() else {
            return Ok(());
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let tmp = path.with_extension(format!("partial.{}", std::process::id()));
        std::fs::write(&tmp, &data).map_err(|e| Error::io(&tmp, e))?;
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))?;
        Ok(())
    }

    /// The labels of the kernels built so far (diagnostics).
    pub fn kernel_labels(&self) -> Vec<String> {
        let mut v: Vec<String> = self
            .kernels
            .lock()
            .expect("kernel cache")
            .values()
            .map(|k| k.label.clone())
            .collect();
        v.sort();
        v
    }

    /// Kernels built so far and the time spent building them, s (pipeline set-up; summed over
    /// threads where [`Gpu::parallel_builds`] built them side by side).
    pub fn pipeline_setup(&self) -> (usize, f64) {
        *self.built.lock().expect("build stats")
    }

    /// Build (or fetch from this `Gpu`'s cache) the kernel of `src`. With
    /// [`GpuOptions::validate_kernels`] its bindings are first checked by naga reflection.
    pub fn kernel_from(&self, src: &KernelSource) -> Result<Arc<Kernel>> {
        if let Some(k) = self.kernels.lock().expect("kernel cache").get(src) {
            return Ok(k.clone());
        }
        let wgsl = src.wgsl();
        if self.options.validate_kernels {
            check_bindings(src).map_err(Error::gpu)?;
        }
        let accesses: Vec<Access> = src.bindings.iter().map(|b| b.access).collect();
        let mut k = self.build_kernel(&src.label, &wgsl, &accesses, Some(src))?;
        k.names = src.bindings.iter().map(|b| b.name.clone()).collect();
        let k = Arc::new(k);
        self.kernels
            .lock()
            .expect("kernel cache")
            .insert(src.clone(), k.clone());
        Ok(k)
    }

    /// Bind buffers to a kernel built by [`Gpu::kernel_from`], by binding name (every name
    /// once; order free).
    pub fn bind_named<'b>(&self, kernel: &Kernel, named: &[(&str, Slice<'b>)]) -> Result<Bindings> {
        let mut slices: Vec<Option<Slice<'b>>> = vec![None; kernel.names.len()];
        for (name, s) in named {
            let Some(i) = kernel.names.iter().position(|n| n == name) else {
                return Err(Error::gpu(format!(
                    "kernel {} has no binding named {name} (it has {})",
                    kernel.label,
                    kernel.names.join(", ")
                )));
            };
            if slices[i].replace(*s).is_some() {
                return Err(Error::gpu(format!(
                    "kernel {}: binding {name} given twice",
                    kernel.label
                )));
            }
        }
        let mut out = Vec::with_capacity(slices.len());
        for (i, s) in slices.into_iter().enumerate() {
            out.push(s.ok_or_else(|| {
                Error::gpu(format!(
                    "kernel {}: binding {} not given",
                    kernel.label, kernel.names[i]
                ))
            })?);
        }
        self.bind(kernel, out)
    }

    /// Device memory held in buffers created through this `Gpu` now, and the most held at once
    /// (see [`BufferBytes`]): what the magnifier really allocated, beside the plan of
    /// `Magnifier::memory_estimate`.
    pub fn buffer_bytes(&self) -> BufferBytes {
        BufferBytes {
            live: self.ledger.live.load(Ordering::Relaxed),
            peak: self.ledger.peak.load(Ordering::Relaxed),
        }
    }

    /// What the adapter is and the limits in force.
    pub fn summary(&self) -> &AdapterSummary {
        &self.summary
    }

    /// CPU implementation or real GPU.
    pub fn class(&self) -> AdapterClass {
        self.class
    }

    /// Workgroup memory per workgroup, bytes.
    pub fn workgroup_storage(&self) -> u32 {
        self.limits.max_compute_workgroup_storage_size
    }

    /// Largest storage binding, bytes.
    pub fn max_binding(&self) -> u64 {
        self.limits.max_storage_buffer_binding_size
    }

    /// Largest uniform binding, bytes.
    pub fn max_uniform_binding(&self) -> u64 {
        self.limits.max_uniform_buffer_binding_size
    }

    /// Largest buffer, bytes.
    pub fn max_buffer(&self) -> u64 {
        self.limits.max_buffer_size
    }

    /// Largest dispatch per dimension, workgroups.
    pub fn max_groups_per_dim(&self) -> u32 {
        self.limits.max_compute_workgroups_per_dimension
    }

    /// Largest workgroup, invocations.
    pub fn max_invocations(&self) -> u32 {
        self.limits.max_compute_invocations_per_workgroup
    }

    /// A dispatch grid for `workgroups` workgroups (see [`DeviceLimits::grid`]).
    pub fn grid(&self, workgroups: u64) -> Result<([u32; 3], u32)> {
        self.limits().grid(workgroups)
    }

    /// Whether the adapter's name is known (used in reports).
    pub fn adapter_name(&self) -> String {
        self.adapter.get_info().name
    }

    /// A zero-initialised buffer of `size` bytes (rounded up to 4).
    pub fn buffer(&self, label: &str, size: u64) -> Result<GpuBuffer> {
        let size = size.max(4).div_ceil(4) * 4;
        if size > self.limits.max_buffer_size {
            return Err(Error::gpu(format!(
                "buffer {label} needs {size} bytes, over the adapter's max_buffer_size {}",
                self.limits.max_buffer_size
            )));
        }
        let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size,
            usage: wgpu::BufferUsages::STORAGE
                | wgpu::BufferUsages::UNIFORM
                | wgpu::BufferUsages::COPY_SRC
                | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(GpuBuffer {
            buffer,
            size,
            _held: self.ledger.hold(size),
        })
    }

    /// A buffer holding `data`.
    pub fn buffer_from<T: bytemuck::Pod>(&self, label: &str, data: &[T]) -> Result<GpuBuffer> {
        let buf = self.buffer(label, std::mem::size_of_val(data) as u64)?;
        self.write(&buf, 0, data);
        Ok(buf)
    }

    /// Write `data` at byte `offset` (queued; takes effect before the next submission).
    pub fn write<T: bytemuck::Pod>(&self, buf: &GpuBuffer, offset: u64, data: &[T]) {
        let bytes: &[u8] = bytemuck::cast_slice(data);
        if bytes.is_empty() {
            return;
        }
        if bytes.len().is_multiple_of(4) {
            self.queue.write_buffer(&buf.buffer, offset, bytes);
        } else {
            let mut padded = bytes.to_vec();
            padded.resize(bytes.len().div_ceil(4) * 4, 0);
            self.queue.write_buffer(&buf.buffer, offset, &padded);
        }
    }

    /// Build a compute kernel from WGSL `source` (entry point `main`) whose bindings
    /// `0..accesses.len()` of group 0 have the given access modes.
    pub fn kernel(&self, label: &str, source: &str, accesses: &[Access]) -> Result<Kernel> {
        self.build_kernel(label, source, accesses, None)
    }

    /// [`Gpu::kernel`]; inside [`Gpu::parallel_builds`] the pipeline is handed to the build
    /// pool (the shader module and the layouts are made here, so WGSL errors still come back at
    /// once) and `key` is dropped from the kernel cache if the pipeline fails.
    fn build_kernel(
        &self,
        label: &str,
        source: &str,
        accesses: &[Access],
        key: Option<&KernelSource>,
    ) -> Result<Kernel> {
        let t0 = std::time::Instant::now();
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = self
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
        let entries: Vec<wgpu::BindGroupLayoutEntry> = accesses
            .iter()
            .enumerate()
            .map(|(i, a)| wgpu::BindGroupLayoutEntry {
                binding: i as u32,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty: match a {
                        Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                        Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
                        Access::Uniform => wgpu::BufferBindingType::Uniform,
                    },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            })
            .collect();
        let layout = self
            .device
            .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some(label),
                entries: &entries,
            });
        let pipeline_layout = self
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::gpu(format!("kernel {label} failed to build: {e}")));
        }
        let made = t0.elapsed().as_secs_f64();
        let slot: PipelineSlot = Arc::new(OnceLock::new());
        let build = {
            let device = self.device.clone();
            let cache = self.pipeline_cache.clone();
            let built = self.built.clone();
            let slot = slot.clone();
            let label = label.to_string();
            move || {
                let t = std::time::Instant::now();
                let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
                let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(&label),
                    layout: Some(&pipeline_layout),
                    module: &module,
                    entry_point: Some("main"),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &[],
                        zero_initialize_workgroup_memory: false,
                    },
                    cache: cache.as_ref(),
                });
                let result = match pollster::block_on(scope.pop()) {
                    Some(e) => Err(e.to_string()),
                    None => Ok(pipeline),
                };
                {
                    let mut b = built.lock().expect("build stats");
                    b.0 += 1;
                    b.1 += made + t.elapsed().as_secs_f64();
                }
                let _ = slot.set(result);
            }
        };
        let deferred = DEFERRED.with(|d| d.borrow().is_some());
        match self.pool().filter(|_| deferred) {
            Some(pool) => {
                DEFERRED.with(|d| {
                    if let Some(v) = d.borrow_mut().as_mut() {
                        v.push((label.to_string(), slot.clone(), key.cloned()));
                    }
                });
                if let Err(mpsc::SendError(job)) = pool.send(Box::new(build)) {
                    job();
                }
            }
            None => {
                build();
                if let Some(Err(e)) = slot.get() {
                    return Err(Error::gpu(format!("kernel {label} failed to build: {e}")));
                }
            }
        }
        Ok(Kernel {
            label: label.to_string(),
            pipeline: slot,
            layout,
            accesses: accesses.to_vec(),
            names: Vec::new(),
        })
    }

    /// The build pool: one thread per core (at most 8), started on first use; `None` where no
    /// thread could be started (pipelines are then built on the caller's thread).
    fn pool(&self) -> Option<&mpsc::Sender<BuildJob>> {
        self.pool
            .get_or_init(|| {
                let (tx, rx) = mpsc::channel::<BuildJob>();
                let rx = Arc::new(Mutex::new(rx));
                let n = std::thread::available_parallelism()
                    .map(|n| n.get())
                    .unwrap_or(1)
                    .clamp(1, 8);
                let mut started = 0;
                for i in 0..n {
                    let rx = rx.clone();
                    let spawned = std::thread::Builder::new()
                        .name(format!("phasemag-build-{i}"))
                        .spawn(move || loop {
                            let job = rx.lock().expect("build queue").recv();
                            match job {
                                Ok(job) => job(),
                                Err(_) => break,
                            }
                        });
                    started += spawned.is_ok() as usize;
                }
                (started > 0).then_some(tx)
            })
            .as_ref()
    }

    /// Run `f`, building the pipelines of the kernels it creates side by side on the build pool
    /// (one thread per core) instead of one after another; returns when every one of them is
    /// built, with `f`'s error or else the first build error (a kernel whose pipeline failed is
    /// not kept in the cache). A dispatch inside `f` waits for its own kernel. Nested calls
    /// join the outermost. Outside it, kernels are built on the caller's thread.
    pub fn parallel_builds<T>(&self, f: impl FnOnce() -> Result<T>) -> Result<T> {
        let outermost = DEFERRED.with(|d| {
            let mut d = d.borrow_mut();
            let open = d.is_none();
            if open {
                *d = Some(Vec::new());
            }
            open
        });
        if !outermost {
            return f();
        }
        /// Closes the scope if `f` panics.
        struct Close;
        impl Drop for Close {
            fn drop(&mut self) {
                DEFERRED.with(|d| *d.borrow_mut() = None);
            }
        }
        let close = Close;
        let result = f();
        let pending = DEFERRED.with(|d| d.borrow_mut().take()).unwrap_or_default();
        drop(close);
        let mut failed = None;
        for (label, slot, key) in pending {
            if let Err(e) = slot.wait() {
                if let Some(k) = key {
                    self.kernels.lock().expect("kernel cache").remove(&k);
                }
                failed.get_or_insert_with(|| {
                    Error::gpu(format!("kernel {label} failed to build: {e}"))
                });
            }
        }
        let value = result?;
        match failed {
            Some(e) => Err(e),
            None => Ok(value),
        }
    }

    /// Bind buffers to a kernel's slots (one per declared access, in order).
    pub fn bind<'b>(
        &self,
        kernel: &Kernel,
        slices: impl IntoIterator<Item = Slice<'b>>,
    ) -> Result<Bindings> {
        let slices: Vec<Slice<'b>> = slices.into_iter().collect();
        if slices.len() != kernel.accesses.len() {
            return Err(Error::gpu(format!(
                "kernel {} takes {} bindings, got {}",
                kernel.label,
                kernel.accesses.len(),
                slices.len()
            )));
        }
        for s in &slices {
            let size = s.size.unwrap_or(s.buffer.size - s.offset);
            if size > self.limits.max_storage_buffer_binding_size {
                return Err(Error::gpu(format!(
                    "kernel {} binds {size} bytes, over the adapter's storage binding limit {}",
                    kernel.label, self.limits.max_storage_buffer_binding_size
                )));
            }
        }
        let entries: Vec<wgpu::BindGroupEntry> = slices
            .iter()
            .enumerate()
            .map(|(i, s)| wgpu::BindGroupEntry {
                binding: i as u32,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &s.buffer.buffer,
                    offset: s.offset,
                    size: s.size.and_then(wgpu::BufferSize::new),
                }),
            })
            .collect();
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let group = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&kernel.label),
            layout: &kernel.layout,
            entries: &entries,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(Error::gpu(format!(
                "binding for kernel {} rejected: {e}",
                kernel.label
            )));
        }
        Ok(Bindings { group })
    }

    fn record(&self, batch: &Batch<'_>, timed: bool) -> (wgpu::CommandEncoder, Vec<String>) {
        // Kernels still on the build pool are waited for before the encoder exists.
        for op in &batch.ops {
            if let Op::Dispatch { kernel, .. } = op {
                let _ = kernel.pipeline.wait();
            }
        }
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        let mut names = Vec::new();
        let timer = if timed { self.timer.as_ref() } else { None };
        let mut i = 0;
        let ops = &batch.ops;
        while i < ops.len() {
            match &ops[i] {
                Op::Copy {
                    src,
                    src_offset,
                    dst,
                    dst_offset,
                    size,
                } => {
                    enc.copy_buffer_to_buffer(
                        &src.buffer,
                        *src_offset,
                        &dst.buffer,
                        *dst_offset,
                        *size,
                    );
                    i += 1;
                }
                Op::Download { src, dst } => {
                    enc.copy_buffer_to_buffer(&src.buffer, 0, &dst.buffer, 0, dst.size);
                    i += 1;
                }
                _ => {
                    // A compute pass runs from here to the next stage marker or copy (or, timing
                    // every dispatch, over one dispatch named after its kernel).
                    let mut name = match &ops[i] {
                        Op::Stage(n) => {
                            i += 1;
                            n.clone()
                        }
                        _ => "unnamed".to_string(),
                    };
                    if self.options.time_dispatches && timed {
                        if let Some(Op::Dispatch { kernel, .. }) = ops.get(i) {
                            name = kernel.label.clone();
                        }
                    }
                    let slot = names.len() as u32;
                    let ts = timer.filter(|_| slot < MAX_TIMED_STAGES).map(|t| {
                        wgpu::ComputePassTimestampWrites {
                            query_set: &t.queries,
                            beginning_of_pass_write_index: Some(2 * slot),
                            end_of_pass_write_index: Some(2 * slot + 1),
                        }
                    });
                    let timed_pass = ts.is_some();
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some(&name),
                        timestamp_writes: ts,
                    });
                    while i < ops.len() {
                        match &ops[i] {
                            Op::Dispatch {
                                kernel,
                                bindings,
                                groups,
                                ..
                            } => {
                                // Waits for a kernel still on the build pool. One that
                                // failed there is skipped: its Gpu::parallel_builds returns
                                // the error, so nothing it computed is handed out.
                                if let Ok(pipeline) = kernel.pipeline.wait() {
                                    pass.set_pipeline(pipeline);
                                    pass.set_bind_group(0, &bindings.group, &[]);
                                    pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
                                }
                                i += 1;
                                if self.options.time_dispatches && timed {
                                    break;
                                }
                            }
                            _ => break,
                        }
                    }
                    drop(pass);
                    if timed_pass {
                        names.push(name);
                    }
                }
            }
        }
        (enc, names)
    }

    /// Submit a batch and return without waiting.
    pub fn submit(&self, batch: &Batch<'_>) -> Submission {
        let (enc, _) = self.record(batch, false);
        Submission(self.queue.submit(Some(enc.finish())))
    }

    /// Wait until all submitted work is done.
    pub fn wait(&self) -> Result<()> {
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| Error::gpu(format!("waiting for the GPU failed: {e}")))?;
        Ok(())
    }

    /// Submit a batch, wait for it and return the GPU time of each stage (empty when the adapter
    /// has no timestamp queries).
    pub fn submit_timed(&self, batch: &Batch<'_>) -> Result<Vec<StageTime>> {
        let (mut enc, names) = self.record(batch, true);
        let Some(t) = self.timer.as_ref().filter(|_| !names.is_empty()) else {
            self.queue.submit(Some(enc.finish()));
            self.wait()?;
            return Ok(Vec::new());
        };
        let n = names.len() as u32 * 2;
        enc.resolve_query_set(&t.queries, 0..n, &t.resolve, 0);
        enc.copy_buffer_to_buffer(&t.resolve, 0, &t.readback, 0, n as u64 * 8);
        self.queue.submit(Some(enc.finish()));
        let raw: Vec<u64> = self.map_read(&t.readback, n as u64 * 8)?;
        Ok(names
            .into_iter()
            .enumerate()
            .map(|(k, stage)| StageTime {
                stage,
                ms: raw[2 * k + 1].wrapping_sub(raw[2 * k]) as f64 * t.period_ns * 1e-6,
            })
            .collect())
    }

    fn map_read<T: bytemuck::Pod>(&self, buffer: &wgpu::Buffer, bytes: u64) -> Result<Vec<T>> {
        let slice = buffer.slice(0..bytes);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.wait()?;
        rx.recv()
            .map_err(|_| Error::gpu("readback callback never ran"))?
            .map_err(|e| Error::gpu(format!("readback failed: {e}")))?;
        let out = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| Error::gpu(format!("readback mapping failed: {e}")))?;
            bytemuck::cast_slice::<u8, T>(&view).to_vec()
        };
        buffer.unmap();
        Ok(out)
    }

    /// A staging buffer of `size` bytes (rounded up to 4) for [`Batch::download`].
    pub fn download_buffer(&self, label: &str, size: u64) -> Download {
        let size = size.max(4).div_ceil(4) * 4;
        Download {
            _held: self.ledger.hold(size),
            buffer: self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
            size,
        }
    }

    /// Map every staging buffer with one wait for the GPU and return their contents.
    pub fn read_downloads<T: bytemuck::Pod>(&self, downloads: &[&Download]) -> Result<Vec<Vec<T>>> {
        self.read_downloads_of(downloads, None)
    }

    /// [`Gpu::read_downloads`] waiting only for `submission` (the one that filled them), so
    /// later submissions keep the GPU busy while these results are copied out.
    pub fn read_downloads_of<T: bytemuck::Pod>(
        &self,
        downloads: &[&Download],
        submission: Option<&Submission>,
    ) -> Result<Vec<Vec<T>>> {
        let (tx, rx) = std::sync::mpsc::channel();
        for (k, d) in downloads.iter().enumerate() {
            let tx = tx.clone();
            d.buffer
                .slice(0..d.size)
                .map_async(wgpu::MapMode::Read, move |r| {
                    let _ = tx.send((k, r));
                });
        }
        drop(tx);
        match submission {
            Some(sub) => {
                self.device
                    .poll(wgpu::PollType::Wait {
                        submission_index: Some(sub.0.clone()),
                        timeout: None,
                    })
                    .map_err(|e| Error::gpu(format!("waiting for the GPU failed: {e}")))?;
            }
            None => self.wait()?,
        }
        for _ in 0..downloads.len() {
            let (_, r) = rx
                .recv()
                .map_err(|_| Error::gpu("readback callback never ran"))?;
            r.map_err(|e| Error::gpu(format!("readback failed: {e}")))?;
        }
        let mut out = Vec::with_capacity(downloads.len());
        for d in downloads {
            let v = {
                let view = d
                    .buffer
                    .slice(0..d.size)
                    .get_mapped_range()
                    .map_err(|e| Error::gpu(format!("readback mapping failed: {e}")))?;
                bytemuck::cast_slice::<u8, T>(&view).to_vec()
            };
            d.buffer.unmap();
            out.push(v);
        }
        Ok(out)
    }

    /// Read `count` elements of `T` starting at element `offset` of `buf` (waits for the GPU).
    pub fn read<T: bytemuck::Pod>(
        &self,
        buf: &GpuBuffer,
        offset: usize,
        count: usize,
    ) -> Result<Vec<T>> {
        let esize = std::mem::size_of::<T>() as u64;
        let bytes = count as u64 * esize;
        if bytes == 0 {
            return Ok(Vec::new());
        }
        let start = offset as u64 * esize;
        if start + bytes > buf.size {
            return Err(Error::gpu(format!(
                "read of {bytes} bytes at {start} past the end of a {}-byte buffer",
                buf.size
            )));
        }
        let mut guard = self.staging.lock().expect("staging lock");
        let need = bytes.div_ceil(4) * 4;
        if guard.as_ref().is_none_or(|(s, _)| s.size() < need) {
            // The old one (if any) is released first, so the ledger never counts both.
            *guard = None;
            let size = need.next_power_of_two();
            let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("readback staging"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            *guard = Some((buffer, self.ledger.hold(size)));
        }
        let (staging, _) = guard.as_ref().expect("staging buffer");
        let mut enc = self
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor { label: None });
        enc.copy_buffer_to_buffer(&buf.buffer, start, staging, 0, need);
        self.queue.submit(Some(enc.finish()));
        let mut out: Vec<T> = self.map_read(staging, need)?;
        out.truncate(count);
        Ok(out)
    }
}
