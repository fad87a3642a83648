//! `tapvision._native`: the detector and the RGB-D pose pipeline for Python, without torch.
//!
//! Each object uploads its weights and builds its pipelines once; every call validates its
//! arrays where they enter (dtype, shape, contiguity, size), copies the pixels once and releases
//! the GIL while the GPU and the fits work. Errors are the library's one-line messages:
//! `ValueError` for bad input, files, weights or models; `RuntimeError` for the GPU.
use numpy::ndarray::{Array2, Array3};
use numpy::{
    dtype, Element, IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayDescrMethods, PyArrayMethods, PyUntypedArray,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Instant;
use tapvision::detect::{DetectOptions, Detection, Detector as EngineDetector, PostOptions};
use tapvision::geometry::camera_import::{self, Format, ImportRequest, K4aColorResolution, K4aDepthMode};
use tapvision::geometry::robot::{quaternion_xyzw, tool_rotation};
use tapvision::geometry::{solve_frame, DepthImage, FrameResult, PoseOptions, Rig};
use tapvision::gpu::Gpu;
use tapvision::Error;

/// Images larger than this on either side are refused before anything is copied.
const MAX_SIDE: usize = 16384;

fn py_err(e: Error) -> PyErr {
    match e {
        Error::NoAdapter(_) | Error::Gpu(_) => PyRuntimeError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// One GPU context per process: every object shares its device and pipeline cache, so a second
/// `Detector` of the same model builds no pipeline again. A failed start is not remembered.
fn shared_gpu() -> tapvision::Result<Gpu> {
    static GPU: Mutex<Option<Gpu>> = Mutex::new(None);
    let mut slot = GPU.lock().unwrap_or_else(|p| p.into_inner());
    if let Some(gpu) = slot.as_ref() {
        return Ok(gpu.clone());
    }
    let gpu = Gpu::new()?;
    *slot = Some(gpu.clone());
    Ok(gpu)
}

/// The array behind `obj`, checked to be C-contiguous, of element type `T` and of the given
/// rank, with no side of zero or above [`MAX_SIDE`]; returns its shape.
fn checked_array<'py, T: Element>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    rank: usize,
    layout: &str,
) -> PyResult<Vec<usize>> {
    let py = obj.py();
    let arr = obj.cast::<PyUntypedArray>().map_err(|_| {
        let kind = obj.get_type().name().map(|n| n.to_string()).unwrap_or_else(|_| "?".into());
        PyValueError::new_err(format!("{what} must be a numpy array ({layout}), got {kind}"))
    })?;
    let want = dtype::<T>(py);
    if !arr.dtype().is_equiv_to(&want) {
        return Err(PyValueError::new_err(format!(
            "{what} must be a {want} array ({layout}), got dtype {}",
            arr.dtype()
        )));
    }
    let shape = arr.shape().to_vec();
    if shape.len() != rank {
        return Err(PyValueError::new_err(format!("{what} must be {layout}, got shape {shape:?}")));
    }
    if shape.iter().any(|&s| s == 0 || s > MAX_SIDE) {
        return Err(PyValueError::new_err(format!("{what} has shape {shape:?}: every side must be 1 to {MAX_SIDE}")));
    }
    if !arr.is_c_contiguous() {
        return Err(PyValueError::new_err(format!(
            "{what} is not C-contiguous (a view or slice?): pass numpy.ascontiguousarray({what})"
        )));
    }
    Ok(shape)
}

/// The elements of an array already checked by [`checked_array`].
fn elements<T: Element + Copy>(obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Vec<T>> {
    let arr = obj.cast::<numpy::PyArrayDyn<T>>().map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?;
    let ro = arr.try_readonly().map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?;
    Ok(ro.as_slice().map_err(|e| PyValueError::new_err(format!("{what}: {e}")))?.to_vec())
}

/// An H×W×3 uint8 image as RGB bytes and its (width, height); `bgr` swaps OpenCV's order.
fn rgb_pixels(obj: &Bound<'_, PyAny>, what: &str, bgr: bool) -> PyResult<(Vec<u8>, u32, u32)> {
    let shape = checked_array::<u8>(obj, what, 3, "H×W×3 uint8, RGB")?;
    if shape[2] != 3 {
        return Err(PyValueError::new_err(format!(
            "{what} must be H×W×3 (RGB), got shape {shape:?}: {} channels",
            shape[2]
        )));
    }
    let mut pixels = elements::<u8>(obj, what)?;
    if bgr {
        pixels.chunks_exact_mut(3).for_each(|p| p.swap(0, 2));
    }
    Ok((pixels, shape[1] as u32, shape[0] as u32))
}

/// An H×W uint16 depth image (raw units, × the camera's depth_unit_mm = mm, 0 = no data).
fn depth_image(obj: &Bound<'_, PyAny>) -> PyResult<DepthImage> {
    let shape = checked_array::<u16>(obj, "depth", 2, "H×W uint16")?;
    Ok(DepthImage { width: shape[1] as u32, height: shape[0] as u32, data: elements::<u16>(obj, "depth")? })
}

fn check_unit_interval(name: &str, v: f32) -> PyResult<f32> {
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(PyValueError::new_err(format!("{name} must be in [0, 1], got {v}")))
    }
}

fn detect_options(
    imgsz: Option<u32>,
    conf: f32,
    iou: f32,
    max_det: usize,
    classes: Option<Vec<u32>>,
    agnostic: bool,
    square: bool,
) -> PyResult<DetectOptions> {
    if imgsz.is_some_and(|s| !(32..=MAX_SIDE as u32).contains(&s)) {
        return Err(PyValueError::new_err(format!("imgsz must be 32 to {MAX_SIDE}, got {}", imgsz.unwrap_or(0))));
    }
    Ok(DetectOptions {
        imgsz,
        square,
        post: PostOptions {
            conf: check_unit_interval("conf", conf)?,
            iou: check_unit_interval("iou", iou)?,
            max_det,
            classes,
            agnostic,
            masks: true,
        },
    })
}

/// What `detect` returns, as arrays ready for numpy, made without the GIL.
struct DetectionArrays {
    boxes: Array2<f32>,
    scores: Vec<f32>,
    classes: Vec<i64>,
    masks: Array3<bool>,
}

impl DetectionArrays {
    fn new(dets: &[Detection], width: u32, height: u32) -> DetectionArrays {
        let (w, h) = (width as usize, height as usize);
        let mut boxes = Array2::zeros((dets.len(), 4));
        let mut masks = Array3::from_elem((dets.len(), h, w), false);
        for (i, d) in dets.iter().enumerate() {
            boxes.row_mut(i).iter_mut().zip(d.box_xyxy).for_each(|(b, v)| *b = v);
            if let Some(m) = d.mask.as_ref().filter(|m| (m.width, m.height) == (width, height)) {
                let plane = masks.index_axis_mut(numpy::ndarray::Axis(0), i);
                plane.into_iter().zip(&m.data).for_each(|(b, &v)| *b = v != 0);
            }
        }
        DetectionArrays {
            boxes,
            scores: dets.iter().map(|d| d.score).collect(),
            classes: dets.iter().map(|d| d.class_id as i64).collect(),
            masks,
        }
    }
}

/// Instances found in one image: `boxes` N×4 float32 (x1, y1, x2, y2 in the image's pixels),
/// `scores` N float32, `classes` N int64 (ids into `names`), `masks` N×H×W bool at the image's
/// resolution; `timing_ms` per stage.
#[pyclass(name = "Detections", module = "tapvision", frozen, get_all)]
struct PyDetections {
    boxes: Py<PyArray2<f32>>,
    scores: Py<PyArray1<f32>>,
    classes: Py<PyArray1<i64>>,
    masks: Py<PyArray3<bool>>,
    names: Vec<String>,
    timing_ms: BTreeMap<String, f64>,
}

impl PyDetections {
    fn new(py: Python<'_>, a: DetectionArrays, names: &[String], timing_ms: BTreeMap<String, f64>) -> PyDetections {
        PyDetections {
            boxes: a.boxes.into_pyarray(py).unbind(),
            scores: PyArray1::from_vec(py, a.scores).unbind(),
            classes: PyArray1::from_vec(py, a.classes).unbind(),
            masks: a.masks.into_pyarray(py).unbind(),
            names: names.to_vec(),
            timing_ms,
        }
    }
}

#[pymethods]
impl PyDetections {
    fn __len__(&self, py: Python<'_>) -> usize {
        self.scores.bind(py).len()
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        format!("Detections({} instances)", self.__len__(py))
    }
}

fn detection_timing(t: &tapvision::detect::StageTimings) -> BTreeMap<String, f64> {
    BTreeMap::from([
        ("preprocess".to_string(), t.preprocess_ms),
        ("forward".to_string(), t.forward_ms),
        ("decode_nms".to_string(), t.decode_nms_ms),
        ("masks".to_string(), t.masks_ms),
        ("total".to_string(), t.total_ms()),
    ])
}

/// YOLOv8n-rubber (or any tapvision weights file) on the GPU: `Detector(weights).detect(image)`.
#[pyclass(name = "Detector", module = "tapvision", frozen)]
struct PyDetector {
    engine: Mutex<EngineDetector>,
    names: Vec<String>,
    imgsz: u32,
}

#[pymethods]
impl PyDetector {
    #[new]
    #[pyo3(signature = (weights, imgsz=None, conf=0.25, iou=0.7, max_det=300, classes=None, agnostic=false, square=false))]
    #[allow(clippy::too_many_arguments)] // the keyword arguments of ultralytics' predict
    fn new(
        py: Python<'_>,
        weights: PathBuf,
        imgsz: Option<u32>,
        conf: f32,
        iou: f32,
        max_det: usize,
        classes: Option<Vec<u32>>,
        agnostic: bool,
        square: bool,
    ) -> PyResult<PyDetector> {
        let options = detect_options(imgsz, conf, iou, max_det, classes, agnostic, square)?;
        let engine = py.detach(|| EngineDetector::new(&shared_gpu()?, &weights, options)).map_err(py_err)?;
        Ok(PyDetector { names: engine.names().to_vec(), imgsz: engine.imgsz(), engine: Mutex::new(engine) })
    }

    /// Class names by class id.
    #[getter]
    fn names(&self) -> Vec<String> {
        self.names.clone()
    }

    /// The letterbox size in use.
    #[getter]
    fn imgsz(&self) -> u32 {
        self.imgsz
    }

    /// Detections in an H×W×3 uint8 image (RGB; `bgr=True` for OpenCV's order).
    #[pyo3(signature = (image, bgr=false))]
    fn detect(&self, py: Python<'_>, image: &Bound<'_, PyAny>, bgr: bool) -> PyResult<PyDetections> {
        let (pixels, w, h) = rgb_pixels(image, "image", bgr)?;
        let (arrays, timing) = py
            .detach(|| {
                let mut engine = self.engine.lock().unwrap_or_else(|p| p.into_inner());
                let (dets, t) = engine.detect_bytes(&pixels, w, h, 3)?;
                Ok::<_, Error>((DetectionArrays::new(&dets, w, h), detection_timing(&t)))
            })
            .map_err(py_err)?;
        Ok(PyDetections::new(py, arrays, &self.names, timing))
    }
}

/// One frame's answer: `status` ("ok" or "failed") and `reason`; per cut point `positions`
/// (N×3, mm, depth camera frame) and the unit tool axes `a`, `o`, `n` (N×3 each), as
/// `rotations` (N×3×3, columns o, n, a) and `quaternions_xyzw` (N×4); the trunk
/// `skeleton` (M×3, every 10 mm), `axis` and `radius_mm`; `timing_ms` per stage (as
/// poses.json), and the `detections` the poses came from.
#[pyclass(name = "Solution", module = "tapvision", frozen, get_all)]
struct PySolution {
    status: String,
    reason: Option<String>,
    positions: Py<PyArray2<f64>>,
    a: Py<PyArray2<f64>>,
    o: Py<PyArray2<f64>>,
    n: Py<PyArray2<f64>>,
    /// N×3×3 tool rotations, columns (o, n, a).
    rotations: Py<PyArray3<f64>>,
    /// N×4 unit quaternions (x, y, z, w) of the rotations, w ≥ 0.
    quaternions_xyzw: Py<PyArray2<f64>>,
    skeleton: Py<PyArray2<f64>>,
    axis: Option<[f64; 3]>,
    radius_mm: Option<f64>,
    timing_ms: BTreeMap<String, f64>,
    detections: Py<PyDetections>,
}

fn rows3(py: Python<'_>, rows: impl ExactSizeIterator<Item = [f64; 3]>) -> Py<PyArray2<f64>> {
    let n = rows.len();
    let flat: Vec<f64> = rows.flatten().collect();
    Array2::from_shape_vec((n, 3), flat).expect("n rows of 3").into_pyarray(py).unbind()
}

#[pymethods]
impl PySolution {
    /// True when the frame was solved.
    #[getter]
    fn ok(&self) -> bool {
        self.status == "ok"
    }

    fn __repr__(&self, py: Python<'_>) -> String {
        match &self.reason {
            None => format!("Solution(ok, {} poses)", self.positions.bind(py).shape()[0]),
            Some(r) => format!("Solution(failed: {r})"),
        }
    }
}

/// Camera rig from a camera.json path or a dict in the same format.
fn rig_from(camera: &Bound<'_, PyAny>) -> PyResult<Rig> {
    if let Ok(dict) = camera.cast::<PyDict>() {
        let json = camera.py().import("json")?.call_method1("dumps", (dict,))?;
        return Rig::from_json(json.extract::<String>()?.as_bytes(), "camera dict").map_err(py_err);
    }
    let path: PathBuf = camera
        .extract()
        .map_err(|_| PyValueError::new_err("camera must be a path to camera.json or a dict in its format"))?;
    Rig::load(&path).map_err(py_err)
}

/// Keyword names in `camera_import`'s messages (the library names options by their role).
fn keyword(key: &str) -> String {
    match key {
        "from" => "source".into(),
        "registered" => "registered=True".into(),
        k => k.into(),
    }
}

/// camera.json as a dict from the calibration files RGB-D drivers write (docs/cameras.md):
/// `tapvision camera import` with its options as keywords. The dict is what `Pipeline` takes.
#[pyfunction(name = "camera_import")]
#[pyo3(signature = (
    source, *, color=None, depth=None, depth_to_color=None, calibration=None, registered=false,
    depth_unit_mm=1.0, depth_mode="nfov-unbinned", color_resolution="1080p"
))]
#[allow(clippy::too_many_arguments)]
fn py_camera_import<'py>(
    py: Python<'py>,
    source: &str,
    color: Option<PathBuf>,
    depth: Option<PathBuf>,
    depth_to_color: Option<PathBuf>,
    calibration: Option<PathBuf>,
    registered: bool,
    depth_unit_mm: f64,
    depth_mode: &str,
    color_resolution: &str,
) -> PyResult<Bound<'py, PyAny>> {
    let request = ImportRequest {
        from: Format::from_name(source).map_err(py_err)?,
        color: color.as_deref(),
        depth: depth.as_deref(),
        depth_to_color: depth_to_color.as_deref(),
        calibration: calibration.as_deref(),
        registered,
        depth_unit_mm,
        depth_mode: K4aDepthMode::from_name(depth_mode).map_err(py_err)?,
        color_resolution: K4aColorResolution::from_name(color_resolution).map_err(py_err)?,
    };
    let text = py.detach(|| camera_import::import(&request, keyword)?.to_json()).map_err(py_err)?;
    py.import("json")?.call_method1("loads", (text,))
}

/// Detection and the pose pipeline for one camera: `Pipeline(weights, camera).solve(color, depth)`.
#[pyclass(name = "Pipeline", module = "tapvision", frozen)]
struct PyPipeline {
    engine: Mutex<EngineDetector>,
    names: Vec<String>,
    rig: Rig,
    options: PoseOptions,
}

#[pymethods]
impl PyPipeline {
    #[new]
    #[pyo3(signature = (weights, camera, imgsz=None, conf=0.25))]
    fn new(
        py: Python<'_>,
        weights: PathBuf,
        camera: &Bound<'_, PyAny>,
        imgsz: Option<u32>,
        conf: f32,
    ) -> PyResult<PyPipeline> {
        let rig = rig_from(camera)?;
        let d = PostOptions::default();
        let options = detect_options(imgsz, conf, d.iou, d.max_det, None, false, false)?;
        let engine = py.detach(|| EngineDetector::new(&shared_gpu()?, &weights, options)).map_err(py_err)?;
        Ok(PyPipeline {
            names: engine.names().to_vec(),
            engine: Mutex::new(engine),
            rig,
            options: PoseOptions::default(),
        })
    }

    /// Poses for one frame: `color` H×W×3 uint8 at the camera's colour size (RGB; `bgr=True`
    /// for OpenCV's order), `depth` H×W uint16 at its depth size.
    #[pyo3(signature = (color, depth, bgr=false))]
    fn solve(
        &self,
        py: Python<'_>,
        color: &Bound<'_, PyAny>,
        depth: &Bound<'_, PyAny>,
        bgr: bool,
    ) -> PyResult<PySolution> {
        let (pixels, w, h) = rgb_pixels(color, "color", bgr)?;
        let depth = depth_image(depth)?;
        let (want_w, want_h) = (self.rig.color.width, self.rig.color.height);
        if (w, h) != (want_w, want_h) {
            return Err(PyValueError::new_err(format!(
                "color is {w}x{h} but the camera's colour image is {want_w}x{want_h}"
            )));
        }
        let (dw, dh) = (self.rig.depth.pinhole.width, self.rig.depth.pinhole.height);
        if (depth.width, depth.height) != (dw, dh) {
            return Err(PyValueError::new_err(format!(
                "depth is {}x{} but the camera's depth image is {dw}x{dh}",
                depth.width, depth.height
            )));
        }
        let (arrays, det_timing, result) = py
            .detach(|| {
                let start = Instant::now();
                let mut engine = self.engine.lock().unwrap_or_else(|p| p.into_inner());
                let (dets, t) = engine.detect_bytes(&pixels, w, h, 3)?;
                let gpu = shared_gpu()?;
                let mut result = solve_frame(&gpu, &self.rig, (w, h), &depth, &dets, &self.options);
                result.timing_ms.insert("detection".into(), t.total_ms());
                result.timing_ms.insert("library_call".into(), start.elapsed().as_secs_f64() * 1e3);
                Ok::<_, Error>((DetectionArrays::new(&dets, w, h), detection_timing(&t), result))
            })
            .map_err(py_err)?;
        let detections = Py::new(py, PyDetections::new(py, arrays, &self.names, det_timing))?;
        Ok(solution(py, result, detections))
    }
}

fn solution(py: Python<'_>, r: FrameResult, detections: Py<PyDetections>) -> PySolution {
    let skeleton = r.skeleton.as_ref().map(|s| s.sample(10.0)).unwrap_or_default();
    let rotations: Vec<_> = r.poses.iter().map(tool_rotation).collect();
    let quaternions: Vec<f64> = rotations.iter().flat_map(quaternion_xyzw).collect();
    let flat: Vec<f64> = rotations.iter().flatten().flatten().copied().collect();
    PySolution {
        status: if r.ok() { "ok" } else { "failed" }.to_string(),
        reason: r.failure.clone(),
        positions: rows3(py, r.poses.iter().map(|p| p.position)),
        a: rows3(py, r.poses.iter().map(|p| p.a)),
        o: rows3(py, r.poses.iter().map(|p| p.o)),
        n: rows3(py, r.poses.iter().map(|p| p.n)),
        rotations: Array3::from_shape_vec((r.poses.len(), 3, 3), flat).expect("3x3 per pose").into_pyarray(py).unbind(),
        quaternions_xyzw: Array2::from_shape_vec((r.poses.len(), 4), quaternions)
            .expect("4 per pose")
            .into_pyarray(py)
            .unbind(),
        skeleton: rows3(py, skeleton.into_iter()),
        axis: r.skeleton.as_ref().map(|s| s.axis),
        radius_mm: r.skeleton.as_ref().map(|s| s.radius_mm),
        timing_ms: r.timing_ms,
        detections,
    }
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyDetector>()?;
    m.add_class::<PyDetections>()?;
    m.add_class::<PyPipeline>()?;
    m.add_class::<PySolution>()?;
    m.add_function(wrap_pyfunction!(py_camera_import, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
