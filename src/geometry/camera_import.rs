//! camera.json ([`Rig`]) from the calibration files RGB-D drivers and tools write
//! (docs/cameras.md): ROS `sensor_msgs/CameraInfo` YAML, Open3D's `PinholeCameraIntrinsic`
//! JSON, the Azure Kinect / Orbbec Femto calibration JSON, and librealsense's intrinsics and
//! extrinsics as JSON. Every file is size-checked before it is read, every field it needs is
//! named when missing or of the wrong type (with the file), every number must be finite, and the
//! result passes [`Rig::validate`].
use super::camera::{DepthIntrinsics, Distortion, Extrinsics, Intrinsics, Rig};
use super::robot::BaseFromCamera;
use crate::error::{Error, Result};
use serde_json::Value;
use std::path::{Path, PathBuf};

/// Largest calibration file read (real ones are a few KiB; a k4a calibration about 10 KiB).
pub const MAX_FILE_BYTES: u64 = 1 << 20;

/// Distortion coefficients (5 or 8, OpenCV's order) as camera.json holds them; all zero means
/// no distortion.
fn distortion_of(d: impl Into<Distortion>) -> Option<Distortion> {
    let d = d.into();
    (!d.is_zero()).then_some(d)
}

/// The file's bytes, refused unread when larger than [`MAX_FILE_BYTES`].
fn read_limited(path: &Path) -> Result<Vec<u8>> {
    let len = std::fs::metadata(path).map_err(|e| Error::io(path, e))?.len();
    if len > MAX_FILE_BYTES {
        return Err(Error::io(path, format!("is {len} bytes: a calibration file may hold at most {MAX_FILE_BYTES}")));
    }
    crate::files::read_file(path)
}

fn read_json(path: &Path) -> Result<Value> {
    serde_json::from_slice(&read_limited(path)?).map_err(|e| Error::io(path, format!("not JSON: {e}")))
}

/// YAML (JSON is YAML too) as a JSON tree.
fn read_yaml(path: &Path) -> Result<Value> {
    serde_yaml_ng::from_slice(&read_limited(path)?).map_err(|e| Error::io(path, format!("not YAML: {e}")))
}

/// A parsed file and its path, for errors that name both the file and the field.
struct Doc<'a> {
    path: &'a Path,
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

impl Doc<'_> {
    fn err(&self, msg: impl std::fmt::Display) -> Error {
        Error::io(self.path, msg)
    }

    /// Field `key` of `v` (an object), `at` the field's full name for the message.
    fn get<'v>(&self, v: &'v Value, key: &str, at: &str) -> Result<&'v Value> {
        match v.get(key) {
            Some(x) if !x.is_null() => Ok(x),
            _ => Err(self.err(format!("missing field `{at}`"))),
        }
    }

    fn num(&self, v: &Value, at: &str) -> Result<f64> {
        match v.as_f64() {
            Some(x) if x.is_finite() => Ok(x),
            Some(x) => Err(self.err(format!("field `{at}` is {x}: it must be finite"))),
            None => Err(self.err(format!("field `{at}` must be a number, got {}", kind(v)))),
        }
    }

    fn field_num(&self, v: &Value, key: &str, at: &str) -> Result<f64> {
        self.num(self.get(v, key, at)?, at)
    }

    fn field_u32(&self, v: &Value, key: &str, at: &str) -> Result<u32> {
        let x = self.get(v, key, at)?;
        x.as_u64()
            .and_then(|n| u32::try_from(n).ok())
            .ok_or_else(|| self.err(format!("field `{at}` must be a non-negative integer, got {x}")))
    }

    fn field_str<'v>(&self, v: &'v Value, key: &str, at: &str) -> Result<&'v str> {
        let x = self.get(v, key, at)?;
        x.as_str().ok_or_else(|| self.err(format!("field `{at}` must be a string, got {}", kind(x))))
    }

    /// An array of finite numbers, exactly `n` when given.
    fn field_nums(&self, v: &Value, key: &str, at: &str, n: Option<usize>) -> Result<Vec<f64>> {
        let x = self.get(v, key, at)?;
        let items = x.as_array().ok_or_else(|| self.err(format!("field `{at}` must be an array, got {}", kind(x))))?;
        if let Some(n) = n {
            if items.len() != n {
                return Err(self.err(format!("field `{at}` must hold {n} numbers, got {}", items.len())));
            }
        }
        items.iter().enumerate().map(|(i, item)| self.num(item, &format!("{at}[{i}]"))).collect()
    }
}

/// A 3×3 camera matrix (row-major K) as pinhole intrinsics: no skew, last row [0, 0, 1].
fn from_k(doc: &Doc, k: &[f64], at: &str, width: u32, height: u32) -> Result<Intrinsics> {
    let zero = [(1, "skew"), (3, "K[1][0]"), (6, "K[2][0]"), (7, "K[2][1]")];
    if let Some((_, what)) = zero.iter().find(|(i, _)| k[*i] != 0.0) {
        return Err(doc.err(format!("field `{at}`: {what} must be 0 (a pinhole camera without skew)")));
    }
    if k[8] != 1.0 {
        return Err(doc.err(format!("field `{at}`: K[2][2] must be 1, got {}", k[8])));
    }
    Ok(Intrinsics { width, height, fx: k[0], fy: k[4], cx: k[2], cy: k[5], distortion: None })
}

/// Validate the imported rig, naming the files it came from.
fn checked(rig: Rig, files: &[&Path]) -> Result<Rig> {
    rig.validate().map_err(|e| {
        let names: Vec<String> = files.iter().map(|p| p.display().to_string()).collect();
        Error::input(format!("{}: {e}", names.join(", ")))
    })?;
    Ok(rig)
}

/// The depth → colour transform file (`p_color = R·p_depth + t`): the same JSON or YAML as
/// `pose --base-from-camera` reads (`matrix` 4×4 in mm, or `rotation` 3×3 row-major or
/// `quaternion_xyzw` with `translation_m` or `translation_mm`).
pub fn depth_to_color_file(path: &Path) -> Result<Extrinsics> {
    let v = read_yaml(path)?;
    let bytes = serde_json::to_vec(&v).map_err(|e| Error::io(path, e))?;
    let t = BaseFromCamera::from_json(&bytes).map_err(|e| Error::io(path, e))?;
    let r = t.rotation;
    let rotation = [r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2]];
    Ok(Extrinsics { rotation, translation_mm: t.translation_mm })
}

/// The two cameras of a separate depth camera, or a registered depth image.
pub enum DepthSource<'a> {
    /// The depth camera's file and the depth → colour transform file.
    Camera { depth: &'a Path, depth_to_color: &'a Path },
    /// Depth registered to colour: the colour camera's intrinsics serve both.
    Registered,
}

fn rig_of(color: Intrinsics, depth: Option<(Intrinsics, Extrinsics)>, depth_unit_mm: f64) -> Rig {
    match depth {
        None => Rig::registered(color, depth_unit_mm),
        Some((pinhole, depth_to_color)) => {
            Rig { registered: false, color, depth: DepthIntrinsics { pinhole, depth_unit_mm }, depth_to_color }
        }
    }
}

/// One camera of a ROS `sensor_msgs/CameraInfo` YAML (the camera_calibration /
/// camera_info_manager file): `image_width`, `image_height`, `camera_matrix.data` (row-major K),
/// `distortion_model` (`plumb_bob` = k1 k2 p1 p2 k3; `rational_polynomial` = k1 k2 p1 p2 k3 k4
/// k5 k6, kept as 8 coefficients; `none`), `distortion_coefficients.data`. `rectification_matrix`
/// and `projection_matrix` are not read (the raw image's K and D are the camera).
pub fn ros_camera_info(path: &Path) -> Result<Intrinsics> {
    let doc = Doc { path };
    let v = read_yaml(path)?;
    if !v.is_object() {
        return Err(doc.err("not a CameraInfo YAML: expected a mapping with image_width, camera_matrix, ..."));
    }
    let width = doc.field_u32(&v, "image_width", "image_width")?;
    let height = doc.field_u32(&v, "image_height", "image_height")?;
    let km = doc.get(&v, "camera_matrix", "camera_matrix")?;
    for key in ["rows", "cols"] {
        if let Some(n) = km.get(key) {
            if n.as_u64() != Some(3) {
                return Err(doc.err(format!("field `camera_matrix.{key}` must be 3, got {n}")));
            }
        }
    }
    let k = doc.field_nums(km, "data", "camera_matrix.data", Some(9))?;
    let mut c = from_k(&doc, &k, "camera_matrix.data", width, height)?;
    let model = doc.field_str(&v, "distortion_model", "distortion_model")?;
    let dm = doc.get(&v, "distortion_coefficients", "distortion_coefficients")?;
    let d = doc.field_nums(dm, "data", "distortion_coefficients.data", None)?;
    let need = |n: usize| -> Result<()> {
        if d.len() != n {
            return Err(doc.err(format!(
                "field `distortion_coefficients.data` must hold {n} numbers for distortion_model {model}, got {}",
                d.len()
            )));
        }
        Ok(())
    };
    c.distortion = match model {
        "plumb_bob" => {
            need(5)?;
            distortion_of([d[0], d[1], d[2], d[3], d[4]])
        }
        "rational_polynomial" => {
            need(8)?;
            distortion_of([d[0], d[1], d[2], d[3], d[4], d[5], d[6], d[7]])
        }
        "none" | "" if d.iter().all(|&x| x == 0.0) => None,
        other => {
            return Err(doc.err(format!(
                "field `distortion_model`: `{other}` is not supported (accepted: plumb_bob, rational_polynomial, none \
                 with no coefficients)"
            )))
        }
    };
    Ok(c)
}

/// A rig from ROS CameraInfo YAML files: the colour camera's, and the depth camera's with the
/// depth → colour transform, or none for depth registered to colour (e.g. a driver's
/// `aligned_depth_to_color` topic, whose camera_info is the colour camera's).
pub fn from_ros(color: &Path, depth: DepthSource, depth_unit_mm: f64) -> Result<Rig> {
    from_intrinsics_files(ros_camera_info, color, depth, depth_unit_mm)
}

/// A rig from one intrinsics file per camera read by `read` (colour, and depth with the
/// transform, or registered), checked as camera.json is.
fn from_intrinsics_files(
    read: fn(&Path) -> Result<Intrinsics>,
    color: &Path,
    depth: DepthSource,
    depth_unit_mm: f64,
) -> Result<Rig> {
    let c = read(color)?;
    match depth {
        DepthSource::Registered => checked(rig_of(c, None, depth_unit_mm), &[color]),
        DepthSource::Camera { depth, depth_to_color } => {
            let d = read(depth)?;
            let t = depth_to_color_file(depth_to_color)?;
            checked(rig_of(c, Some((d, t)), depth_unit_mm), &[color, depth, depth_to_color])
        }
    }
}

/// Open3D's `PinholeCameraIntrinsic` JSON: `width`, `height`, `intrinsic_matrix` (9 numbers,
/// COLUMN-major: [fx, 0, 0, 0, fy, 0, cx, cy, 1]). No distortion.
pub fn open3d_intrinsic(path: &Path) -> Result<Intrinsics> {
    let doc = Doc { path };
    let v = read_json(path)?;
    if !v.is_object() {
        return Err(
            doc.err("not an Open3D PinholeCameraIntrinsic: expected an object with width, height, intrinsic_matrix")
        );
    }
    let width = doc.field_u32(&v, "width", "width")?;
    let height = doc.field_u32(&v, "height", "height")?;
    let m = doc.field_nums(&v, "intrinsic_matrix", "intrinsic_matrix", Some(9))?;
    // Column-major: element (row i, column j) is m[3j + i].
    let k: Vec<f64> = (0..9).map(|n| m[3 * (n % 3) + n / 3]).collect();
    from_k(&doc, &k, "intrinsic_matrix", width, height)
}

/// A rig from Open3D intrinsics files (colour, and depth with the transform, or registered).
pub fn from_open3d(color: &Path, depth: DepthSource, depth_unit_mm: f64) -> Result<Rig> {
    from_intrinsics_files(open3d_intrinsic, color, depth, depth_unit_mm)
}

/// The Azure Kinect (and Orbbec Femto, through its k4a wrapper) depth modes: the depth image
/// is a crop of the (binned) 1024×1024 sensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum K4aDepthMode {
    /// 320x288
    Nfov2x2binned,
    /// 640x576
    NfovUnbinned,
    /// 512x512
    Wfov2x2binned,
    /// 1024x1024
    WfovUnbinned,
    /// 1024x1024
    PassiveIr,
}

/// The Azure Kinect colour resolutions: a crop of the (scaled) 4096×3072 sensor.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum K4aColorResolution {
    #[value(name = "720p")]
    P720,
    #[value(name = "1080p")]
    P1080,
    #[value(name = "1440p")]
    P1440,
    #[value(name = "1536p")]
    P1536,
    #[value(name = "2160p")]
    P2160,
    #[value(name = "3072p")]
    P3072,
}

/// How k4a turns a sensor calibration into a mode's: (binned resolution, crop offset, output
/// resolution), as `transformation_get_mode_specific_*_camera_calibration` hard-codes them.
type ModeInfo = ([f64; 2], [f64; 2], [u32; 2]);

impl K4aDepthMode {
    fn info(self) -> ModeInfo {
        match self {
            K4aDepthMode::Nfov2x2binned => ([512.0, 512.0], [96.0, 90.0], [320, 288]),
            K4aDepthMode::NfovUnbinned => ([1024.0, 1024.0], [192.0, 180.0], [640, 576]),
            K4aDepthMode::Wfov2x2binned => ([512.0, 512.0], [0.0, 0.0], [512, 512]),
            K4aDepthMode::WfovUnbinned | K4aDepthMode::PassiveIr => ([1024.0, 1024.0], [0.0, 0.0], [1024, 1024]),
        }
    }
}

impl K4aColorResolution {
    fn info(self) -> ModeInfo {
        match self {
            K4aColorResolution::P720 => ([1280.0, 960.0], [0.0, 120.0], [1280, 720]),
            K4aColorResolution::P1080 => ([1920.0, 1440.0], [0.0, 180.0], [1920, 1080]),
            K4aColorResolution::P1440 => ([2560.0, 1920.0], [0.0, 240.0], [2560, 1440]),
            K4aColorResolution::P1536 => ([2048.0, 1536.0], [0.0, 0.0], [2048, 1536]),
            K4aColorResolution::P2160 => ([3840.0, 2880.0], [0.0, 360.0], [3840, 2160]),
            K4aColorResolution::P3072 => ([4096.0, 3072.0], [0.0, 0.0], [4096, 3072]),
        }
    }
}

/// One camera of a k4a calibration: normalised, 0-cornered [cx, cy, fx, fy] and the distortion,
/// and its pose `p_camera = R·p_world + t` (mm).
struct K4aCamera {
    norm: [f64; 4],
    distortion: Option<Distortion>,
    sensor: [u32; 2],
    rotation: [f64; 9],
    translation_mm: [f64; 3],
}

fn k4a_camera(doc: &Doc, cameras: &[Value], location: &str) -> Result<K4aCamera> {
    let (i, cam) = cameras
        .iter()
        .enumerate()
        .find(|(_, c)| c.get("Location").and_then(Value::as_str) == Some(location))
        .ok_or_else(|| doc.err(format!("no camera with `Location` {location} in `CalibrationInformation.Cameras`")))?;
    let at = |f: &str| format!("CalibrationInformation.Cameras[{i}].{f}");
    let intr = doc.get(cam, "Intrinsics", &at("Intrinsics"))?;
    let model = doc.field_str(intr, "ModelType", &at("Intrinsics.ModelType"))?;
    if model != "CALIBRATION_LensDistortionModelBrownConrady" {
        return Err(doc.err(format!(
            "field `{}`: {model} is not supported (accepted: CALIBRATION_LensDistortionModelBrownConrady)",
            at("Intrinsics.ModelType")
        )));
    }
    let pat = at("Intrinsics.ModelParameters");
    let p = doc.field_nums(intr, "ModelParameters", &pat, None)?;
    if p.len() < 14 {
        return Err(doc.err(format!("field `{pat}` must hold at least 14 numbers, got {}", p.len())));
    }
    // [cx, cy, fx, fy, k1, k2, k3, k4, k5, k6, codx, cody, p2, p1, (metric_radius)]: OpenCV's
    // rational model, 5 coefficients when k4 = k5 = k6 = 0.
    if p[10] != 0.0 || p[11] != 0.0 {
        return Err(doc.err(format!(
            "field `{pat}`: a centre of distortion (codx, cody) = ({}, {}) is not supported",
            p[10], p[11]
        )));
    }
    let sensor = [
        doc.field_u32(cam, "SensorWidth", &at("SensorWidth"))?,
        doc.field_u32(cam, "SensorHeight", &at("SensorHeight"))?,
    ];
    let rt = doc.get(cam, "Rt", &at("Rt"))?;
    let r = doc.field_nums(rt, "Rotation", &at("Rt.Rotation"), Some(9))?;
    let t = doc.field_nums(rt, "Translation", &at("Rt.Translation"), Some(3))?;
    Ok(K4aCamera {
        norm: [p[0], p[1], p[2], p[3]],
        distortion: if p[7..10].iter().all(|&x| x == 0.0) {
            distortion_of([p[4], p[5], p[13], p[12], p[6]])
        } else {
            distortion_of([p[4], p[5], p[13], p[12], p[6], p[7], p[8], p[9]])
        },
        sensor,
        rotation: r.try_into().unwrap_or([0.0; 9]),
        translation_mm: [t[0] * 1000.0, t[1] * 1000.0, t[2] * 1000.0],
    })
}

/// A mode's pixel intrinsics from normalised 0-cornered ones (k4a's
/// `transformation_get_mode_specific_camera_calibration` with pixelised, 0-centred output:
/// scale by the binned resolution, subtract the crop offset, then 0.5 so that pixel centres are
/// integers).
fn k4a_pixels(cam: &K4aCamera, norm: [f64; 4], (binned, crop, out): ModeInfo) -> Intrinsics {
    let [cx, cy, fx, fy] = norm;
    Intrinsics {
        width: out[0],
        height: out[1],
        fx: fx * binned[0],
        fy: fy * binned[1],
        cx: cx * binned[0] - crop[0] - 0.5,
        cy: cy * binned[1] - crop[1] - 0.5,
        distortion: cam.distortion,
    }
}

/// A rig from an Azure Kinect / Orbbec Femto calibration JSON (`k4a_device_get_raw_calibration`,
/// or the `calibration.json` of an MKV's attachment) for one depth mode and colour resolution.
/// `registered`: depth transformed to the colour camera (`k4a_transformation_depth_image_to_color_camera`),
/// depth mode then irrelevant. Depth unit 1 mm.
pub fn from_k4a(path: &Path, depth_mode: K4aDepthMode, color_res: K4aColorResolution, registered: bool) -> Result<Rig> {
    let doc = Doc { path };
    let v = read_json(path)?;
    let info = doc.get(&v, "CalibrationInformation", "CalibrationInformation")?;
    let cams = doc.get(info, "Cameras", "CalibrationInformation.Cameras")?;
    let cams = cams.as_array().ok_or_else(|| {
        doc.err(format!("field `CalibrationInformation.Cameras` must be an array, got {}", kind(cams)))
    })?;
    let color = k4a_camera(&doc, cams, "CALIBRATION_CameraLocationPV0")?;
    let [w, h] = color.sensor;
    let mut norm = color.norm;
    if w * 9 / 16 == h {
        // A legacy 16:9 calibration: k4a first maps it to the 4:3 sensor (normalised, 0-cornered).
        let [cx, cy, fx, fy] = norm;
        norm = [cx, (cy * 2304.0 + 384.0) / 3072.0, fx, fy * 2304.0 / 3072.0];
    } else if w * 3 / 4 != h {
        return Err(doc.err(format!("colour camera's SensorWidth x SensorHeight {w}x{h} is neither 4:3 nor 16:9")));
    }
    let c = k4a_pixels(&color, norm, color_res.info());
    if registered {
        return checked(Rig::registered(c, 1.0), &[path]);
    }
    let depth = k4a_camera(&doc, cams, "CALIBRATION_CameraLocationD0")?;
    if depth.sensor != [1024, 1024] {
        return Err(doc.err(format!(
            "depth camera's SensorWidth x SensorHeight is {}x{}: the k4a depth modes are defined for 1024x1024",
            depth.sensor[0], depth.sensor[1]
        )));
    }
    let d = k4a_pixels(&depth, depth.norm, depth_mode.info());
    // Each Rt is the camera's pose p_cam = R·p_world + t (k4a's world: the depth camera, whose
    // Rt is the identity); depth → colour = world→colour ∘ (world→depth)⁻¹.
    let (rd, td, rc, tc) = (&depth.rotation, &depth.translation_mm, &color.rotation, &color.translation_mm);
    let mut r = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            r[3 * i + j] = (0..3).map(|k| rc[3 * i + k] * rd[3 * j + k]).sum();
        }
    }
    let t = [0, 1, 2].map(|i| tc[i] - (0..3).map(|j| r[3 * i + j] * td[j]).sum::<f64>());
    let rig = rig_of(c, Some((d, Extrinsics { rotation: r, translation_mm: t })), 1.0);
    checked(rig, &[path])
}

/// librealsense's distortion model names (`rs2_distortion_to_string`, the enum's names, or
/// pyrealsense2's `distortion.brown_conrady`), as OpenCV distortion where it maps.
fn realsense_distortion(doc: &Doc, model: &str, coeffs: &[f64], at: &str) -> Result<Option<Distortion>> {
    let m = model.to_ascii_lowercase().replace(['_', '-'], " ");
    let m = m.trim_start_matches("rs2 distortion ").trim_start_matches("distortion.").trim();
    let c = [coeffs[0], coeffs[1], coeffs[2], coeffs[3], coeffs[4]];
    let zero = c.iter().all(|&x| x == 0.0);
    match m {
        "none" if zero => Ok(None),
        "brown conrady" => Ok(distortion_of(c)),
        "modified brown conrady" | "inverse brown conrady" if zero => Ok(None),
        "modified brown conrady" | "inverse brown conrady" | "none" => Err(doc.err(format!(
            "field `{at}.model`: {model} with coefficients {c:?} does not map to OpenCV's k1 k2 p1 p2 k3 (accepted: \
             Brown Conrady, and None / Modified / Inverse Brown Conrady with all-zero coefficients)"
        ))),
        _ => Err(doc.err(format!(
            "field `{at}.model`: {model} is not supported (accepted: Brown Conrady, None, and Modified / Inverse Brown \
             Conrady with all-zero coefficients)"
        ))),
    }
}

fn realsense_intrinsics(doc: &Doc, v: &Value, at: &str) -> Result<Intrinsics> {
    let o = doc.get(v, at, at)?;
    let f = |k: &str| format!("{at}.{k}");
    let coeffs = doc.field_nums(o, "coeffs", &f("coeffs"), Some(5))?;
    let model = doc.field_str(o, "model", &f("model"))?;
    Ok(Intrinsics {
        width: doc.field_u32(o, "width", &f("width"))?,
        height: doc.field_u32(o, "height", &f("height"))?,
        fx: doc.field_num(o, "fx", &f("fx"))?,
        fy: doc.field_num(o, "fy", &f("fy"))?,
        cx: doc.field_num(o, "ppx", &f("ppx"))?,
        cy: doc.field_num(o, "ppy", &f("ppy"))?,
        distortion: realsense_distortion(doc, model, &coeffs, at)?,
    })
}

/// A rig from librealsense's structs as JSON (docs/cameras.md): `depth_scale` (metres per depth
/// unit), `color` and `depth` as `rs2_intrinsics` (`width`, `height`, `ppx`, `ppy`, `fx`, `fy`,
/// `model`, `coeffs`[5]) and `depth_to_color` as `rs2_extrinsics` (`rotation`[9] COLUMN-major,
/// `translation`[3] in metres). `registered` (depth aligned to colour by `rs2::align`): only
/// `color` and `depth_scale` are read.
pub fn from_realsense(path: &Path, registered: bool) -> Result<Rig> {
    let doc = Doc { path };
    let v = read_json(path)?;
    if !v.is_object() {
        return Err(
            doc.err("not a RealSense calibration: expected an object with depth_scale, color, depth, depth_to_color")
        );
    }
    let scale = doc.field_num(&v, "depth_scale", "depth_scale")?;
    let depth_unit_mm = scale * 1000.0;
    let c = realsense_intrinsics(&doc, &v, "color")?;
    if registered {
        return checked(Rig::registered(c, depth_unit_mm), &[path]);
    }
    let d = realsense_intrinsics(&doc, &v, "depth")?;
    let e = doc.get(&v, "depth_to_color", "depth_to_color")?;
    let rot = doc.field_nums(e, "rotation", "depth_to_color.rotation", Some(9))?;
    let t = doc.field_nums(e, "translation", "depth_to_color.translation", Some(3))?;
    // Column-major: element (row i, column j) is rotation[3j + i].
    let rotation = [0, 1, 2, 3, 4, 5, 6, 7, 8].map(|n| rot[3 * (n % 3) + n / 3]);
    let ex = Extrinsics { rotation, translation_mm: [t[0] * 1000.0, t[1] * 1000.0, t[2] * 1000.0] };
    checked(rig_of(c, Some((d, ex)), depth_unit_mm), &[path])
}

/// The calibration formats [`import`] reads.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    /// ROS sensor_msgs/CameraInfo YAML, one file per camera (--color, --depth, --depth-to-color).
    Ros,
    /// Open3D PinholeCameraIntrinsic JSON, one file per camera (--color, --depth, --depth-to-color).
    Open3d,
    /// Azure Kinect / Orbbec Femto calibration JSON (--calibration, --depth-mode, --color-resolution).
    K4a,
    /// librealsense intrinsics and extrinsics as JSON (--calibration).
    Realsense,
}

/// A value of a `clap::ValueEnum` by its command-line name (for callers without clap: Python).
fn by_name<T: clap::ValueEnum>(what: &str, name: &str) -> Result<T> {
    T::from_str(name, false).map_err(|_| {
        let names: Vec<String> = T::value_variants()
            .iter()
            .filter_map(|v| v.to_possible_value())
            .map(|p| p.get_name().to_string())
            .collect();
        Error::input(format!("{what} `{name}` is not one of {}", names.join(", ")))
    })
}

impl Format {
    /// The format by its `--from` name (ros, open3d, k4a, realsense).
    pub fn from_name(name: &str) -> Result<Format> {
        by_name("source", name)
    }

    pub fn name(self) -> &'static str {
        match self {
            Format::Ros => "ros",
            Format::Open3d => "open3d",
            Format::K4a => "k4a",
            Format::Realsense => "realsense",
        }
    }
}

impl K4aDepthMode {
    /// The mode by its `--depth-mode` name (nfov-unbinned, ...).
    pub fn from_name(name: &str) -> Result<K4aDepthMode> {
        by_name("depth mode", name)
    }
}

impl K4aColorResolution {
    /// The resolution by its `--color-resolution` name (720p, 1080p, ...).
    pub fn from_name(name: &str) -> Result<K4aColorResolution> {
        by_name("colour resolution", name)
    }
}

/// What `camera import` is given (the CLI's options, the Python `camera_import`'s keywords).
#[derive(Clone, Debug)]
pub struct ImportRequest<'a> {
    pub from: Format,
    /// ros, open3d: the colour camera's file.
    pub color: Option<&'a Path>,
    /// ros, open3d: the depth camera's file (not with `registered`).
    pub depth: Option<&'a Path>,
    /// ros, open3d: the depth → colour transform file (not with `registered`).
    pub depth_to_color: Option<&'a Path>,
    /// k4a, realsense: the calibration file.
    pub calibration: Option<&'a Path>,
    pub registered: bool,
    /// ros, open3d: depth PNG value × this = mm.
    pub depth_unit_mm: f64,
    pub depth_mode: K4aDepthMode,
    pub color_resolution: K4aColorResolution,
}

impl ImportRequest<'_> {
    /// The files the request reads, in the order given.
    pub fn inputs(&self) -> Vec<&Path> {
        [self.color, self.depth, self.depth_to_color, self.calibration].into_iter().flatten().collect()
    }
}

/// The rig of an import request: each format's files checked to be the ones it takes; `flag`
/// names an option in the messages (`--depth-to-color` on the command line, `depth_to_color`
/// in Python).
pub fn import(r: &ImportRequest, flag: fn(&str) -> String) -> Result<Rig> {
    let from = format!("{} {}", flag("from"), r.from.name());
    let need = |v: Option<&Path>, key: &str, extra: &str| -> Result<PathBuf> {
        v.map(Path::to_path_buf).ok_or_else(|| Error::input(format!("{from} needs {}{extra}", flag(key))))
    };
    let refuse = |v: Option<&Path>, key: &str, why: &str| -> Result<()> {
        match v {
            Some(_) => Err(Error::input(format!("{from} does not take {}{why}", flag(key)))),
            None => Ok(()),
        }
    };
    match r.from {
        Format::Ros | Format::Open3d => {
            refuse(r.calibration, "calibration", "")?;
            let color = need(r.color, "color", "")?;
            let files = if r.registered {
                let why = format!(" with {}", flag("registered"));
                refuse(r.depth, "depth", &why)?;
                refuse(r.depth_to_color, "depth_to_color", &why)?;
                None
            } else {
                let depth = need(r.depth, "depth", &format!(" (or {})", flag("registered")))?;
                Some((depth, need(r.depth_to_color, "depth_to_color", "")?))
            };
            let src = match &files {
                None => DepthSource::Registered,
                Some((depth, depth_to_color)) => DepthSource::Camera { depth, depth_to_color },
            };
            if r.from == Format::Ros {
                from_ros(&color, src, r.depth_unit_mm)
            } else {
                from_open3d(&color, src, r.depth_unit_mm)
            }
        }
        Format::K4a | Format::Realsense => {
            for (v, key) in [(r.color, "color"), (r.depth, "depth"), (r.depth_to_color, "depth_to_color")] {
                refuse(v, key, "")?;
            }
            let cal = need(r.calibration, "calibration", "")?;
            if r.from == Format::K4a {
                from_k4a(&cal, r.depth_mode, r.color_resolution, r.registered)
            } else {
                from_realsense(&cal, r.registered)
            }
        }
    }
}
