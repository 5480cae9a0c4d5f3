//! The native half of the `phasemag` Python package: thin wrappers over the Rust library.
//! numpy arrays are read in place one frame at a time (a memory-mapped array streams); the GIL
//! is released while the GPU works, and a worker thread does the work while the calling thread
//! polls for signals, so Ctrl-C raises `KeyboardInterrupt` at the next frame (set-up such as
//! kernel compilation is not interruptible).
//! The Python-facing API, its docstrings and type stubs are in `phasemag/__init__.py(i)`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::OnceLock;
use std::time::Duration;

use numpy::{PyArrayDyn, PyArrayMethods, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{
    PyIndexError, PyKeyboardInterrupt, PyOSError, PyRuntimeError, PyValueError,
};
use pyo3::prelude::*;

use phasemag::frame::Frame;
use phasemag::gpu::Gpu;
use phasemag::magnify::colour::{rgb_to_yiq, yiq_to_rgb};
use phasemag::Error;

/// The one GPU context of the process (the best adapter, as the CLI picks it).
fn gpu() -> PyResult<&'static Gpu> {
    static GPU: OnceLock<Result<Gpu, String>> = OnceLock::new();
    GPU.get_or_init(|| Gpu::new().map_err(|e| e.to_string()))
        .as_ref()
        .map_err(|e| PyRuntimeError::new_err(e.clone()))
}

/// Library errors as Python exceptions, with the same one-line messages: parameters →
/// `ValueError`, files → `OSError`, the GPU → `RuntimeError`, an interrupt →
/// `KeyboardInterrupt`.
fn py_err(e: Error) -> PyErr {
    let msg = e.line();
    match e {
        Error::Param { .. } | Error::Unsupported(_) => PyValueError::new_err(msg),
        Error::Input { .. } | Error::Io { .. } | Error::NoSpace { .. } | Error::Tool { .. } => {
            PyOSError::new_err(msg)
        }
        Error::Cancelled => PyKeyboardInterrupt::new_err(msg),
        Error::Gpu(_) | Error::NoAdapter { .. } => PyRuntimeError::new_err(msg),
    }
}

/// Run `work` on a worker thread with the GIL released; the calling thread checks for signals
/// every 50 ms and, on one, sets the flag `work` polls and re-raises the signal's exception.
fn interruptible<T: Send>(
    py: Python<'_>,
    work: impl FnOnce(&AtomicBool) -> phasemag::Result<T> + Send,
) -> PyResult<T> {
    let cancel = AtomicBool::new(false);
    let mut interrupt: Option<PyErr> = None;
    let result = py.detach(|| {
        std::thread::scope(|s| {
            let handle = s.spawn(|| work(&cancel));
            while !handle.is_finished() {
                std::thread::sleep(Duration::from_millis(50));
                if interrupt.is_none() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        interrupt = Some(e);
                        cancel.store(true, Ordering::Relaxed);
                    }
                }
            }
            handle.join()
        })
    });
    if let Some(e) = interrupt {
        return Err(e);
    }
    match result {
        Ok(r) => r.map_err(py_err),
        Err(_) => Err(PyRuntimeError::new_err(
            "phasemag: the worker thread panicked",
        )),
    }
}

/// An observer that asks the library to stop when the flag is set.
struct Cancel<'a>(&'a AtomicBool);

impl phasemag::observe::Observer for Cancel<'_> {
    fn cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

fn check(cancel: &AtomicBool) -> phasemag::Result<()> {
    if cancel.load(Ordering::Relaxed) {
        Err(Error::Cancelled)
    } else {
        Ok(())
    }
}

/// A (T, H, W[, 3]) numpy array of uint8, uint16 or float32, read in place.
enum Samples<'a> {
    U8(&'a [u8]),
    U16(&'a [u16]),
    F32(&'a [f32]),
}

/// A borrowed frame stack: its samples and shape.
struct Stack<'a> {
    samples: Samples<'a>,
    frames: usize,
    height: usize,
    width: usize,
    channels: usize,
}

impl Stack<'_> {
    fn frame(&self, t: usize) -> Frame {
        let n = self.height * self.width * self.channels;
        let r = t * n..(t + 1) * n;
        let data: Vec<f32> = match &self.samples {
            Samples::U8(s) => s[r].iter().map(|&v| v as f32 / 255.0).collect(),
            Samples::U16(s) => s[r].iter().map(|&v| v as f32 / 65535.0).collect(),
            Samples::F32(s) => s[r].to_vec(),
        };
        Frame {
            width: self.width,
            height: self.height,
            channels: self.channels,
            data,
        }
    }
}

/// Borrowed views that keep the numpy arrays alive and read-only while the stack is in use.
enum Views<'py> {
    U8(PyReadonlyArrayDyn<'py, u8>),
    U16(PyReadonlyArrayDyn<'py, u16>),
    F32(PyReadonlyArrayDyn<'py, f32>),
}

fn views<'py>(frames: &Bound<'py, PyAny>) -> PyResult<Views<'py>> {
    if let Ok(a) = frames.extract::<PyReadonlyArrayDyn<'py, u8>>() {
        return Ok(Views::U8(a));
    }
    if let Ok(a) = frames.extract::<PyReadonlyArrayDyn<'py, u16>>() {
        return Ok(Views::U16(a));
    }
    if let Ok(a) = frames.extract::<PyReadonlyArrayDyn<'py, f32>>() {
        return Ok(Views::F32(a));
    }
    Err(PyValueError::new_err(
        "invalid frames: give a numpy array of uint8, uint16 or float32 (float32 in [0, 1])",
    ))
}

fn shape_of(shape: &[usize], one_frame: bool) -> PyResult<(usize, usize, usize, usize)> {
    let bad = || {
        PyValueError::new_err(format!(
            "invalid frames: shape {shape:?}; give {}",
            if one_frame {
                "(H, W) or (H, W, 3)"
            } else {
                "(T, H, W) or (T, H, W, 3)"
            }
        ))
    };
    let s: Vec<usize> = if one_frame {
        std::iter::once(1).chain(shape.iter().copied()).collect()
    } else {
        shape.to_vec()
    };
    let (t, h, w, c) = match s.as_slice() {
        [t, h, w] => (*t, *h, *w, 1),
        [t, h, w, 3] => (*t, *h, *w, 3),
        _ => return Err(bad()),
    };
    if t == 0 || h == 0 || w == 0 {
        return Err(bad());
    }
    Ok((t, h, w, c))
}

impl<'py> Views<'py> {
    fn stack(&self, one_frame: bool) -> PyResult<Stack<'_>> {
        let not_contiguous = |_| {
            PyValueError::new_err(
                "invalid frames: the array must be C-contiguous (np.ascontiguousarray)",
            )
        };
        let (shape, samples) = match self {
            Views::U8(a) => (
                a.shape().to_vec(),
                Samples::U8(a.as_slice().map_err(not_contiguous)?),
            ),
            Views::U16(a) => (
                a.shape().to_vec(),
                Samples::U16(a.as_slice().map_err(not_contiguous)?),
            ),
            Views::F32(a) => (
                a.shape().to_vec(),
                Samples::F32(a.as_slice().map_err(not_contiguous)?),
            ),
        };
        let (frames, height, width, channels) = shape_of(&shape, one_frame)?;
        Ok(Stack {
            samples,
            frames,
            height,
            width,
            channels,
        })
    }
}

/// A float32 array of `shape` from `data`.
fn array<'py>(
    py: Python<'py>,
    data: Vec<f32>,
    shape: &[usize],
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    numpy::PyArray1::from_vec(py, data).reshape(shape.to_vec())
}

fn parse<T: std::str::FromStr<Err = Error>>(s: &str) -> PyResult<T> {
    s.parse::<T>().map_err(py_err)
}

// ------------------------------------------------------------------------------------------
// info, bound

/// The adapter phasemag uses, as JSON (the Python side returns a dict).
#[pyfunction]
fn info_json() -> PyResult<String> {
    let g = gpu()?;
    serde_json::to_string(g.summary()).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// The α bound (Eq. 19) and α_max (Eq. 20), as JSON.
#[pyfunction]
#[pyo3(signature = (wavelength, p2p, epsilon=1.0))]
fn bound_json(wavelength: f64, p2p: f64, epsilon: f64) -> PyResult<String> {
    let b = phasemag::metrics::magnification_bound(wavelength, p2p, epsilon).map_err(py_err)?;
    serde_json::to_string(&b).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

// ------------------------------------------------------------------------------------------
// recordings

/// A recording opened by `phasemag.open`.
#[pyclass(module = "phasemag._phasemag", unsendable)]
struct Recording {
    source: Option<Box<dyn phasemag::video::FrameSource>>,
    info: phasemag::video::SourceInfo,
}

impl Recording {
    fn source(&mut self) -> PyResult<&mut Box<dyn phasemag::video::FrameSource>> {
        self.source
            .as_mut()
            .ok_or_else(|| PyRuntimeError::new_err("the recording is in use by another call"))
    }
}

#[pymethods]
impl Recording {
    fn __len__(&self) -> usize {
        self.info.frames
    }

    /// Frames per second of the stored frames, or None.
    #[getter]
    fn fps(&self) -> Option<f64> {
        self.info.fps
    }

    /// (H, W) or (H, W, 3).
    #[getter]
    fn shape(&self) -> Vec<usize> {
        let mut s = vec![self.info.height, self.info.width];
        if self.info.channels == 3 {
            s.push(3);
        }
        s
    }

    /// Effective bits per sample.
    #[getter]
    fn bits(&self) -> u32 {
        self.info.effective_bits
    }

    /// What `phasemag probe` says, as JSON.
    fn info_json(&self) -> PyResult<String> {
        serde_json::to_string(&self.info).map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// Frame `index` as float32 in [0, 1] of the file's full scale.
    fn __getitem__<'py>(
        &mut self,
        py: Python<'py>,
        index: isize,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let n = self.info.frames as isize;
        let i = if index < 0 { index + n } else { index };
        if i < 0 || i >= n {
            return Err(PyIndexError::new_err(format!(
                "frame {index} of a {n}-frame recording"
            )));
        }
        let shape = self.shape();
        let f = self.source()?.read_frame(i as usize).map_err(py_err)?;
        array(py, f.data, &shape)
    }
}

/// Open a recording (image directory, Photron, Phantom, video).
#[pyfunction]
fn open(path: std::path::PathBuf) -> PyResult<Recording> {
    let src = phasemag::video::open(&path, &phasemag::video::Limits::default()).map_err(py_err)?;
    let info = src.info().clone();
    Ok(Recording {
        source: Some(src),
        info,
    })
}

/// Frames from an array or a recording, read by index on a worker thread.
enum Input<'a> {
    Stack(Stack<'a>),
    Recording(Box<dyn phasemag::video::FrameSource>),
}

impl Input<'_> {
    fn dims(&self) -> (usize, usize, usize, usize) {
        match self {
            Input::Stack(s) => (s.frames, s.height, s.width, s.channels),
            Input::Recording(r) => {
                let i = r.info();
                (i.frames, i.height, i.width, i.channels)
            }
        }
    }
    fn fps(&self) -> Option<f64> {
        match self {
            Input::Stack(_) => None,
            Input::Recording(r) => r.info().fps,
        }
    }
    fn read(&mut self, t: usize) -> phasemag::Result<Frame> {
        match self {
            Input::Stack(s) => Ok(s.frame(t)),
            Input::Recording(r) => r.read_frame(t),
        }
    }
}

/// Run `f` on the frames of `frames` (a numpy array or a `Recording`); a recording's reader is
/// lent to `f` and given back afterwards, whatever `f` returns.
fn with_input<R>(
    frames: &Bound<'_, PyAny>,
    f: impl FnOnce(&mut Input<'_>) -> PyResult<R>,
) -> PyResult<R> {
    if let Ok(rec) = frames.cast::<Recording>() {
        let src =
            rec.borrow_mut().source.take().ok_or_else(|| {
                PyRuntimeError::new_err("the recording is in use by another call")
            })?;
        let mut input = Input::Recording(src);
        let r = f(&mut input);
        if let Input::Recording(src) = input {
            rec.borrow_mut().source = Some(src);
        }
        return r;
    }
    let v = views(frames)?;
    let stack = v.stack(false)?;
    f(&mut Input::Stack(stack))
}

// ------------------------------------------------------------------------------------------
// magnify

#[allow(clippy::too_many_arguments)]
fn params(
    alpha: f64,
    band: (f64, f64),
    fps: f64,
    pyramid: &str,
    orientations: Option<usize>,
    depth: &str,
    temporal: &str,
    order: usize,
    sigma: f64,
    attenuate: bool,
    reference_frame: usize,
    keep_highpass: bool,
) -> PyResult<phasemag::magnify::MagnifyParams> {
    let mut p = phasemag::magnify::MagnifyParams::new(alpha, band, fps);
    p.pyramid = phasemag::pyramid::PyramidSpec::new(parse(pyramid)?);
    p.pyramid.orientations = orientations;
    p.pyramid.depth = parse(depth)?;
    p.temporal = match temporal {
        "ideal" => phasemag::magnify::Temporal::Ideal,
        "butterworth" => phasemag::magnify::Temporal::Butterworth { order },
        t => {
            return Err(PyValueError::new_err(format!(
                "invalid temporal: {t:?}; use \"ideal\" or \"butterworth\""
            )))
        }
    };
    p.sigma = sigma;
    p.attenuate = attenuate;
    p.reference = reference_frame;
    p.keep_highpass = keep_highpass;
    p.validate().map_err(py_err)?;
    Ok(p)
}

/// A magnification method by name (`"eulerian"`, `"lagrangian"` with its field's grid step and
/// window half-width, px).
fn magnification_of(
    name: &str,
    step_px: usize,
    radius_px: f64,
) -> PyResult<phasemag::magnify::Magnification> {
    use phasemag::magnify::Magnification;
    match name.trim() {
        "eulerian" => Ok(Magnification::Eulerian),
        "lagrangian" => Ok(Magnification::Lagrangian(phasemag::lagrangian::FieldSpec {
            step_px,
            radius_px,
        })),
        m => Err(PyValueError::new_err(format!(
            "invalid magnification: {m:?}; use \"eulerian\" or \"lagrangian\""
        ))),
    }
}

fn denoise_of(
    method: Option<&str>,
    window: (usize, usize),
    noise: Option<f64>,
    lambda: f64,
    tol: f64,
    max_iter: usize,
) -> PyResult<phasemag::denoise::Denoise> {
    use phasemag::denoise::{Denoise, TvdParams, WienerParams};
    Ok(match method.unwrap_or("none") {
        "none" => Denoise::None,
        "wiener" => Denoise::Wiener(WienerParams { window, noise }),
        "tvd" => Denoise::Tvd(TvdParams {
            lambda,
            tol,
            max_iter,
        }),
        m => {
            return Err(PyValueError::new_err(format!(
                "invalid denoise: {m:?}; use \"none\", \"wiener\" or \"tvd\""
            )))
        }
    })
}

/// Magnify a clip; float32 frames in [0, 1], same shape as the input. With
/// `magnification="lagrangian"` the Eulerian method's arguments (`pyramid`, `orientations`,
/// `depth`, `sigma`, `attenuate`, `keep_highpass`, `crops`) stay at their defaults; given, they
/// raise `ValueError` naming them, as the CLI refuses its flags.
#[pyfunction]
#[pyo3(signature = (frames, alpha, band, fps=None, pyramid="half-octave", orientations=None, depth="auto", temporal="ideal", order=2, sigma=0.0, attenuate=false, reference_frame=0, keep_highpass=false, denoise=None, window=(15, 15), noise=None, lambda_=0.2, tol=1e-4, max_iter=300, magnification="eulerian", field_step=8, field_radius=16.0, crops=None))]
#[allow(clippy::too_many_arguments)]
fn magnify<'py>(
    py: Python<'py>,
    frames: &Bound<'py, PyAny>,
    alpha: f64,
    band: (f64, f64),
    fps: Option<f64>,
    pyramid: &str,
    orientations: Option<usize>,
    depth: &str,
    temporal: &str,
    order: usize,
    sigma: f64,
    attenuate: bool,
    reference_frame: usize,
    keep_highpass: bool,
    denoise: Option<&str>,
    window: (usize, usize),
    noise: Option<f64>,
    lambda_: f64,
    tol: f64,
    max_iter: usize,
    magnification: &str,
    field_step: usize,
    field_radius: f64,
    crops: Option<&str>,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let den = denoise_of(denoise, window, noise, lambda_, tol, max_iter)?;
    let crops: Option<phasemag::pyramid::Crops> = crops.map(parse).transpose()?;
    let method = magnification_of(magnification, field_step, field_radius)?;
    // As the CLI: the Eulerian method's arguments, given away from their defaults, would be
    // ignored by Lagrangian magnification; say so instead.
    let given: Vec<&str> = [
        (pyramid != "half-octave", "pyramid="),
        (orientations.is_some(), "orientations="),
        (depth != "auto", "depth="),
        (sigma != 0.0, "sigma="),
        (attenuate, "attenuate="),
        (keep_highpass, "keep_highpass="),
        (crops.is_some(), "crops="),
    ]
    .into_iter()
    .filter_map(|(g, name)| g.then_some(name))
    .collect();
    method
        .refuse_eulerian_options(&given, "magnification=\"lagrangian\"")
        .map_err(py_err)?;
    let (data, shape) = with_input(frames, |input| {
        let (t_len, h, w, c) = input.dims();
        let fps = fps.or(input.fps()).ok_or_else(|| {
            PyValueError::new_err(
                "invalid fps: the frames carry no frame rate; give fps= (frames/s)",
            )
        })?;
        let p = params(
            alpha,
            band,
            fps,
            pyramid,
            orientations,
            depth,
            temporal,
            order,
            sigma,
            attenuate,
            reference_frame,
            keep_highpass,
        )?;
        let mut p = p;
        p.magnification = method;
        p.validate().map_err(py_err)?;
        let mut job = phasemag::magnify::driver::MagnifyJob::new(p);
        job.denoise = den;
        job.engine.crops = crops;
        let g = gpu()?;
        let n = h * w * c;
        let result = interruptible(py, |cancel| {
            let fft = phasemag::fft::FftEngine::new(g);
            let mut out = vec![0f32; t_len * n];
            phasemag::magnify::driver::magnify_frames(
                g,
                &fft,
                &job,
                t_len,
                |t| {
                    check(cancel)?;
                    input.read(t)
                },
                |t, _, f| {
                    for (o, &v) in out[t * n..(t + 1) * n].iter_mut().zip(&f.data) {
                        *o = v.clamp(0.0, 1.0);
                    }
                    Ok(())
                },
                &phasemag::observe::Quiet,
            )?;
            Ok(out)
        });
        let mut shape = vec![t_len, h, w];
        if c == 3 {
            shape.push(3);
        }
        result.map(|out| (out, shape))
    })?;
    array(py, data, &shape)
}

/// Streaming magnification (Butterworth) for clips that do not fit memory.
#[pyclass(module = "phasemag._phasemag", unsendable)]
struct Magnifier {
    inner: Option<phasemag::magnify::Magnifier>,
    params: phasemag::magnify::MagnifyParams,
    /// I and Q of colour frames in flight, oldest first.
    chroma: std::collections::VecDeque<Option<(Vec<f32>, Vec<f32>)>>,
    shape: Option<(usize, usize, usize)>,
    t: usize,
}

#[pymethods]
impl Magnifier {
    #[new]
    #[pyo3(signature = (alpha, band, fps, pyramid="half-octave", orientations=None, depth="auto", temporal="butterworth", order=2, sigma=0.0, attenuate=false, keep_highpass=false))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        alpha: f64,
        band: (f64, f64),
        fps: f64,
        pyramid: &str,
        orientations: Option<usize>,
        depth: &str,
        temporal: &str,
        order: usize,
        sigma: f64,
        attenuate: bool,
        keep_highpass: bool,
    ) -> PyResult<Self> {
        if temporal == "ideal" {
            return Err(PyValueError::new_err(
                "invalid temporal: the ideal filter needs the whole clip; use phasemag.magnify() for it, or temporal=\"butterworth\" to stream",
            ));
        }
        let params = params(
            alpha,
            band,
            fps,
            pyramid,
            orientations,
            depth,
            temporal,
            order,
            sigma,
            attenuate,
            0,
            keep_highpass,
        )?;
        Ok(Magnifier {
            inner: None,
            params,
            chroma: Default::default(),
            shape: None,
            t: 0,
        })
    }

    /// Push one frame (H, W) or (H, W, 3); returns the magnified frames that are ready.
    fn push<'py>(
        &mut self,
        py: Python<'py>,
        frame: &Bound<'py, PyAny>,
    ) -> PyResult<Vec<Bound<'py, PyArrayDyn<f32>>>> {
        let v = views(frame)?;
        let stack = v.stack(true)?;
        let dims = (stack.height, stack.width, stack.channels);
        match self.shape {
            None => self.shape = Some(dims),
            Some(s) if s != dims => {
                return Err(PyValueError::new_err(format!(
                    "invalid frame: {}×{}×{} after {}×{}×{} frames; all frames must match",
                    dims.0, dims.1, dims.2, s.0, s.1, s.2
                )))
            }
            _ => {}
        }
        let f = stack.frame(0);
        let (luma, iq) = if f.channels == 3 {
            let [y, i, q] = rgb_to_yiq(&f.data);
            (y, Some((i, q)))
        } else {
            (f.data, None)
        };
        let g = gpu()?;
        if self.inner.is_none() {
            let fft = phasemag::fft::FftEngine::new(g);
            let mut m = py
                .detach(|| {
                    phasemag::magnify::Magnifier::new(g, &fft, dims.0, dims.1, &self.params, 1)
                })
                .map_err(py_err)?;
            m.set_reference(g, &luma).map_err(py_err)?;
            self.inner = Some(m);
        }
        let t = self.t;
        let mut ready = Vec::new();
        let full = self.inner.as_ref().expect("magnifier").in_flight()
            >= phasemag::magnify::FRAMES_IN_FLIGHT;
        if full {
            // The oldest frame first, with its own chroma, before anything else can fail.
            let m = self.inner.as_mut().expect("magnifier");
            let outs = py.detach(|| m.collect(g)).map_err(py_err);
            let chroma = self.chroma.pop_front().flatten();
            ready.push(self.finish_frame(py, outs?, chroma)?);
        }
        let m = self.inner.as_mut().expect("magnifier");
        py.detach(|| m.submit(g, t, &luma)).map_err(py_err)?;
        self.chroma.push_back(iq);
        self.t += 1;
        Ok(ready)
    }

    /// The frames still in flight.
    fn flush<'py>(&mut self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyArrayDyn<f32>>>> {
        let g = gpu()?;
        let mut out = Vec::new();
        while let Some(m) = self.inner.as_mut() {
            let r = py.detach(|| m.flush(g)).map_err(py_err);
            match r? {
                Some(outs) => {
                    let chroma = self.chroma.pop_front().flatten();
                    out.push(self.finish_frame(py, outs, chroma)?)
                }
                None => break,
            }
        }
        Ok(out)
    }
}

impl Magnifier {
    fn finish_frame<'py>(
        &self,
        py: Python<'py>,
        outs: Vec<Vec<f32>>,
        iq: Option<(Vec<f32>, Vec<f32>)>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let (h, w, c) = self.shape.expect("shape");
        let y = outs.into_iter().next().unwrap_or_default();
        let data: Vec<f32> = match iq {
            Some((i, q)) => yiq_to_rgb(&y, &i, &q),
            None => y,
        };
        let data = data.into_iter().map(|v| v.clamp(0.0, 1.0)).collect();
        let shape: Vec<usize> = if c == 3 { vec![h, w, 3] } else { vec![h, w] };
        array(py, data, &shape)
    }
}

// ------------------------------------------------------------------------------------------
// track, denoise, sweep

/// Displacement history (T, 2) of (dx, dy) in px against `reference_frame`.
#[pyfunction]
#[pyo3(signature = (frames, method="phase", roi=None, reference_frame=0))]
fn track<'py>(
    py: Python<'py>,
    frames: &Bound<'py, PyAny>,
    method: &str,
    roi: Option<(usize, usize, usize, usize)>,
    reference_frame: usize,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    use phasemag::track::{make_tracker, phase, Roi, TrackerKind, TrackerOptions};
    let kind: TrackerKind = parse(method)?;
    let roi = roi.map(|(x, y, w, h)| Roi { x, y, w, h });
    let data = with_input(frames, |input| {
        let (t_len, h, w, _) = input.dims();
        if reference_frame >= t_len {
            return Err(PyValueError::new_err(format!(
                "invalid reference_frame: {reference_frame} is outside the {t_len}-frame clip"
            )));
        }
        if let Some(r) = roi {
            r.validate(w, h).map_err(py_err)?;
        }
        let g = if kind.needs_gpu() { Some(gpu()?) } else { None };
        let result = interruptible(py, |cancel| {
            let reference = input.read(reference_frame)?;
            let meter = match g {
                Some(g) => {
                    let fft = phasemag::fft::FftEngine::new(g);
                    Some((
                        g,
                        std::sync::Arc::new(phase::PhaseMeter::new(
                            g,
                            &fft,
                            h,
                            w,
                            &phase::PhaseOptions::default().pyramid,
                        )?),
                    ))
                }
                None => None,
            };
            let opts = TrackerOptions {
                roi,
                ..Default::default()
            };
            let mut tracker = make_tracker(
                kind,
                &reference,
                &opts,
                meter.as_ref().map(|(g, m)| (*g, m)),
            )?;
            let mut out = Vec::with_capacity(2 * t_len);
            for t in 0..t_len {
                check(cancel)?;
                let d = tracker.track(&input.read(t)?)?;
                out.push(d.dx as f32);
                out.push(d.dy as f32);
            }
            Ok((out, t_len))
        });
        result
    })?;
    let (out, t_len) = data;
    array(py, out, &[t_len, 2])
}

/// Phase-based (or other) displacement of many windows at once: `rois` (x, y, w, h) px;
/// returns (P, T, 2) float64 of (dx, dy) px. One GPU pyramid per frame size serves every
/// window.
#[pyfunction]
#[pyo3(signature = (frames, rois, method="phase", reference_frame=0))]
fn track_points<'py>(
    py: Python<'py>,
    frames: &Bound<'py, PyAny>,
    rois: Vec<(usize, usize, usize, usize)>,
    method: &str,
    reference_frame: usize,
) -> PyResult<Bound<'py, numpy::PyArray3<f64>>> {
    use phasemag::track::{make_tracker, phase, Roi, TrackerKind, TrackerOptions};
    let kind: TrackerKind = parse(method)?;
    if rois.is_empty() {
        return Err(PyValueError::new_err("invalid points: none given"));
    }
    let rois: Vec<Roi> = rois
        .into_iter()
        .map(|(x, y, w, h)| Roi { x, y, w, h })
        .collect();
    let (out, t_len) = with_input(frames, |input| {
        let (t_len, h, w, _) = input.dims();
        if reference_frame >= t_len {
            return Err(PyValueError::new_err(format!(
                "invalid reference_frame: {reference_frame} is outside the {t_len}-frame clip"
            )));
        }
        for r in &rois {
            r.validate(w, h).map_err(py_err)?;
        }
        let g = if kind.needs_gpu() { Some(gpu()?) } else { None };
        let p = rois.len();
        let result = interruptible(py, |cancel| {
            let reference = input.read(reference_frame)?;
            let meter = match g {
                Some(g) => {
                    let fft = phasemag::fft::FftEngine::new(g);
                    Some((
                        g,
                        std::sync::Arc::new(phase::PhaseMeter::new(
                            g,
                            &fft,
                            h,
                            w,
                            &phase::PhaseOptions::default().pyramid,
                        )?),
                    ))
                }
                None => None,
            };
            let mut trackers = rois
                .iter()
                .map(|r| {
                    let opts = TrackerOptions {
                        roi: Some(*r),
                        ..Default::default()
                    };
                    make_tracker(
                        kind,
                        &reference,
                        &opts,
                        meter.as_ref().map(|(g, m)| (*g, m)),
                    )
                })
                .collect::<phasemag::Result<Vec<_>>>()?;
            let mut out = vec![0f64; p * t_len * 2];
            for t in 0..t_len {
                check(cancel)?;
                let f = input.read(t)?;
                for (k, tr) in trackers.iter_mut().enumerate() {
                    let d = tr.track(&f)?;
                    out[(k * t_len + t) * 2] = d.dx;
                    out[(k * t_len + t) * 2 + 1] = d.dy;
                }
            }
            Ok((out, t_len))
        });
        result
    })?;
    numpy::PyArray1::from_vec(py, out).reshape([rois.len(), t_len, 2])
}

/// Wiener or TVD enhancement of every frame (colour on Y of YIQ).
#[pyfunction]
#[pyo3(signature = (frames, method="wiener", window=(15, 15), noise=None, lambda_=0.2, tol=1e-4, max_iter=300))]
#[allow(clippy::too_many_arguments)]
fn denoise<'py>(
    py: Python<'py>,
    frames: &Bound<'py, PyAny>,
    method: &str,
    window: (usize, usize),
    noise: Option<f64>,
    lambda_: f64,
    tol: f64,
    max_iter: usize,
) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
    let method = denoise_of(Some(method), window, noise, lambda_, tol, max_iter)?;
    let (data, shape) = with_input(frames, |input| {
        let (t_len, h, w, c) = input.dims();
        let g = gpu()?;
        let result = interruptible(py, |cancel| {
            let d = phasemag::denoise::Denoiser::new(g, h, w, &method)?;
            let n = h * w;
            let inp = g.buffer("denoise input", (n * 4) as u64)?;
            let outb = g.buffer("denoise output", (n * 4) as u64)?;
            let bound = d.bind(g, &inp, &outb)?;
            let mut out = Vec::with_capacity(t_len * n * c);
            for t in 0..t_len {
                check(cancel)?;
                let f = input.read(t)?;
                let (y, iq) = if f.channels == 3 {
                    let [y, i, q] = rgb_to_yiq(&f.data);
                    (y, Some((i, q)))
                } else {
                    (f.data, None)
                };
                g.write(&inp, 0, &y);
                bound.run(g)?;
                let y2: Vec<f32> = g.read(&outb, 0, n)?;
                match iq {
                    Some((i, q)) => out.extend(yiq_to_rgb(&y2, &i, &q)),
                    None => out.extend(y2),
                }
            }
            Ok(out)
        });
        let mut shape = vec![t_len, h, w];
        if c == 3 {
            shape.push(3);
        }
        result.map(|out| (out, shape))
    })?;
    array(py, data, &shape)
}

/// The α-sweep study into `output`; returns the report folder (the Python side reads its
/// tables).
#[pyfunction]
#[pyo3(signature = (output, input=None, alphas="0:12:1", band=None, fps=None, pyramid="half-octave", pyramids=None, depths=None, denoise="none,wiener,tvd", trackers="centroid,centroid-weighted,klt,phase", roi=None, axis=None, epsilon=1.0, wavelength=None, truth=None, reference=None, mm_per_px=None, scale=1.0, frames=None, max_iter=300, magnifications="eulerian", field_step=8, field_radius=16.0, crops=None))]
#[allow(clippy::too_many_arguments)]
fn sweep(
    py: Python<'_>,
    output: std::path::PathBuf,
    input: Option<std::path::PathBuf>,
    alphas: &str,
    band: Option<(f64, f64)>,
    fps: Option<f64>,
    pyramid: &str,
    pyramids: Option<&str>,
    depths: Option<&str>,
    denoise: &str,
    trackers: &str,
    roi: Option<(usize, usize, usize, usize)>,
    axis: Option<&str>,
    epsilon: f64,
    wavelength: Option<f64>,
    truth: Option<std::path::PathBuf>,
    reference: Option<std::path::PathBuf>,
    mm_per_px: Option<f64>,
    scale: f64,
    frames: Option<usize>,
    max_iter: usize,
    magnifications: &str,
    field_step: usize,
    field_radius: f64,
    crops: Option<&str>,
) -> PyResult<std::path::PathBuf> {
    use phasemag::study;
    use phasemag::util::parse_list as list;
    let alphas = study::setup::parse_alphas(alphas).map_err(py_err)?;
    let mut magnify = phasemag::magnify::MagnifyParams::new(
        alphas.first().copied().unwrap_or(0.0),
        band.unwrap_or((4.0, 6.0)),
        fps.unwrap_or(f64::NAN),
    );
    magnify.pyramid = phasemag::pyramid::PyramidSpec::new(parse(pyramid)?);
    let tvd = phasemag::denoise::TvdParams {
        max_iter,
        ..Default::default()
    };
    let config = study::StudyConfig {
        input: match input {
            Some(p) => study::StudyInput::Recording(p),
            None => study::StudyInput::Builtin {
                scale,
                frames: frames.unwrap_or(125),
            },
        },
        limits: phasemag::video::Limits::default(),
        alphas,
        magnify,
        fps,
        banks: list(pyramids).map_err(py_err)?,
        depths: list(depths).map_err(py_err)?,
        denoise: phasemag::denoise::Denoise::parse_list(denoise, Default::default(), tvd)
            .map_err(py_err)?,
        trackers: list(Some(trackers)).map_err(py_err)?,
        magnifications: magnifications
            .split(',')
            .map(|m| magnification_of(m, field_step, field_radius))
            .collect::<PyResult<_>>()?,
        roi: roi.map(|(x, y, w, h)| phasemag::track::Roi { x, y, w, h }),
        axis_x: match axis {
            None => None,
            Some("x") => Some(true),
            Some("y") => Some(false),
            Some(a) => {
                return Err(PyValueError::new_err(format!(
                    "invalid axis: {a:?}; use \"x\" or \"y\""
                )))
            }
        },
        epsilon,
        wavelength,
        truth: study::TruthSpec::from_files(truth.as_deref(), reference.as_deref())
            .map_err(py_err)?,
        mm_per_px,
        engine: phasemag::magnify::EngineConfig {
            crops: crops.map(parse).transpose()?,
            ..Default::default()
        },
    };
    let g = gpu()?;
    interruptible(py, |cancel| {
        study::run_study(g, &config, &output, &Cancel(cancel)).map(|o| o.report)
    })
    .map(|report| {
        report
            .parent()
            .map(|p| p.to_path_buf())
            .unwrap_or(output.clone())
    })
}

/// A frame source over the frames of a Python call (array or recording).
struct InputSource<'a, 'b> {
    input: &'a mut Input<'b>,
    info: phasemag::video::SourceInfo,
}

impl phasemag::video::FrameSource for InputSource<'_, '_> {
    fn info(&self) -> &phasemag::video::SourceInfo {
        &self.info
    }

    fn read_frame(&mut self, index: usize) -> phasemag::Result<Frame> {
        if index >= self.info.frames {
            return Err(Error::param(
                "frame index",
                format!("frame {index} of a {}-frame input", self.info.frames),
            ));
        }
        self.input.read(index)
    }
}

/// Vibration modes of `frames` into the folder `output` (as `phasemag modes`); returns
/// `summary.json` as text (the Python side reads the tables).
#[pyfunction]
#[pyo3(signature = (frames, output, fps=None, roi=None, grid=8, points=None, axis="both", level=None, band=None, max_modes=10, segment=None, mm_per_px=None, reference_frame=0, gifs=true, magnify_modes=false))]
#[allow(clippy::too_many_arguments)]
fn modes(
    py: Python<'_>,
    frames: &Bound<'_, PyAny>,
    output: std::path::PathBuf,
    fps: Option<f64>,
    roi: Option<(usize, usize, usize, usize)>,
    grid: usize,
    points: Option<Vec<(f64, f64)>>,
    axis: &str,
    level: Option<usize>,
    band: Option<(f64, f64)>,
    max_modes: usize,
    segment: Option<usize>,
    mm_per_px: Option<f64>,
    reference_frame: usize,
    gifs: bool,
    magnify_modes: bool,
) -> PyResult<String> {
    use phasemag::modes::{Axis, ModesParams};
    let axis = match axis {
        "x" => Axis::X,
        "y" => Axis::Y,
        "both" => Axis::Both,
        a => {
            return Err(PyValueError::new_err(format!(
                "invalid axis: {a:?}; use \"x\", \"y\" or \"both\""
            )))
        }
    };
    let p = ModesParams {
        roi: roi.map(|(x, y, w, h)| phasemag::track::Roi { x, y, w, h }),
        grid,
        points,
        axis,
        level,
        band,
        max_modes,
        segment,
        mm_per_px,
        fps,
        reference_frame,
        gifs,
        magnify_modes,
    };
    let g = gpu()?;
    with_input(frames, |input| {
        let (t, h, w, c) = input.dims();
        let mut info = phasemag::video::SourceInfo::new("numpy", w, h, t, 16);
        info.channels = c;
        info.fps = input.fps();
        let label = output.display().to_string();
        interruptible(py, |cancel| {
            let mut src = InputSource { input, info };
            phasemag::modes::run_modes(g, &mut src, "INPUT", &output, &p, &Cancel(cancel))
                .map(|_| ())
        })?;
        let path = output.join("summary.json");
        std::fs::read_to_string(&path)
            .map_err(|e| PyOSError::new_err(format!("{label}: cannot read summary.json: {e}")))
    })
}

#[pymodule]
fn _phasemag(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(info_json, m)?)?;
    m.add_function(wrap_pyfunction!(bound_json, m)?)?;
    m.add_function(wrap_pyfunction!(open, m)?)?;
    m.add_function(wrap_pyfunction!(magnify, m)?)?;
    m.add_function(wrap_pyfunction!(track, m)?)?;
    m.add_function(wrap_pyfunction!(track_points, m)?)?;
    m.add_function(wrap_pyfunction!(denoise, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(modes, m)?)?;
    m.add_class::<Recording>()?;
    m.add_class::<Magnifier>()?;
    Ok(())
}
