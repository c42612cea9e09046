//! Calibration interchange, read and written:
//! - the project's calibration JSON:
//!   `{"cameras":[{"name","width","height","K":[[..],[..],[..]],"dist":[..],"model":"standard|fisheye","rvec":[..],"tvec":[..]}]}`
//! - Anipose's calibration TOML (`[cam_0] name, size, matrix, distortions, rotation, translation`)
//! - OpenCV FileStorage YAML (`camera_matrix`, `distortion_coefficients`, `image_width`,
//!   `image_height`; one camera per file, optional `rvec`/`tvec`).
//!
//! The format is chosen by extension: `.json`, `.toml`, `.yml`/`.yaml`.

use crate::geometry::camera::validate_camera;
use crate::geometry::{Camera, LensModel};
use crate::io::{parse_json, parse_toml, read_text, write_atomic};
use crate::{Error, Result};
use nalgebra::{Matrix3, Vector3};
use opencv::core::{FileStorage, FileStorage_Mode, Mat, MatTraitConst};
use opencv::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// The calibration of a set of cameras.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CalibrationSet {
    pub cameras: Vec<Camera>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonFile {
    cameras: Vec<JsonCamera>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JsonCamera {
    name: String,
    width: u32,
    height: u32,
    #[serde(rename = "K")]
    k: [[f64; 3]; 3],
    #[serde(default)]
    dist: Vec<f64>,
    #[serde(default)]
    model: LensModel,
    #[serde(default)]
    rvec: [f64; 3],
    #[serde(default)]
    tvec: [f64; 3],
}

impl From<&Camera> for JsonCamera {
    fn from(c: &Camera) -> Self {
        JsonCamera {
            name: c.name.clone(),
            width: c.width,
            height: c.height,
            k: [
                [c.k[(0, 0)], c.k[(0, 1)], c.k[(0, 2)]],
                [c.k[(1, 0)], c.k[(1, 1)], c.k[(1, 2)]],
                [c.k[(2, 0)], c.k[(2, 1)], c.k[(2, 2)]],
            ],
            dist: c.dist.clone(),
            model: c.model,
            rvec: [c.rvec.x, c.rvec.y, c.rvec.z],
            tvec: [c.tvec.x, c.tvec.y, c.tvec.z],
        }
    }
}

impl From<JsonCamera> for Camera {
    fn from(c: JsonCamera) -> Self {
        Camera {
            name: c.name,
            width: c.width,
            height: c.height,
            k: Matrix3::from_fn(|r, col| c.k[r][col]),
            dist: c.dist,
            model: c.model,
            rvec: Vector3::from(c.rvec),
            tvec: Vector3::from(c.tvec),
        }
    }
}

#[derive(Serialize, Deserialize)]
struct AniposeCamera {
    name: String,
    size: [u32; 2],
    matrix: [[f64; 3]; 3],
    distortions: Vec<f64>,
    rotation: [f64; 3],
    translation: [f64; 3],
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    fisheye: bool,
}

impl CalibrationSet {
    /// Loads by extension (`.json`, `.toml` = Anipose, `.yml`/`.yaml` = OpenCV).
    pub fn load(path: &Path) -> Result<Self> {
        let text = read_text(path)?;
        Self::parse(path, &text)
    }

    /// As [`CalibrationSet::load`] on text already read: the format from `path`'s extension,
    /// then every camera validated (`path` names the file in errors).
    pub fn parse(path: &Path, text: &str) -> Result<Self> {
        let set = match extension(path).as_str() {
            "json" => Self::from_json(path, text)?,
            "toml" => Self::from_anipose(path, text)?,
            "yml" | "yaml" | "xml" => Self::from_opencv_yaml(path, text)?,
            other => return Err(unknown_format(path, other)),
        };
        set.validate(path)?;
        Ok(set)
    }

    /// Writes by extension, atomically.
    pub fn save(&self, path: &Path) -> Result<()> {
        self.validate(path)?;
        let text = match extension(path).as_str() {
            "json" => self.to_json(),
            "toml" => self.to_anipose(),
            "yml" | "yaml" => self.to_opencv_yaml(path)?,
            other => return Err(unknown_format(path, other)),
        };
        write_atomic(path, text.as_bytes())
    }

    /// Every camera valid and names unique.
    pub fn validate(&self, path: &Path) -> Result<()> {
        let mut seen = std::collections::HashSet::new();
        for (i, c) in self.cameras.iter().enumerate() {
            validate_camera(c, path)?;
            if !seen.insert(c.name.as_str()) {
                return Err(Error::invalid(
                    path,
                    format!("cameras[{i}].name"),
                    format!("duplicate camera name '{}'", c.name),
                ));
            }
        }
        Ok(())
    }

    pub fn camera(&self, name: &str) -> Option<&Camera> {
        self.cameras.iter().find(|c| c.name == name)
    }

    /// Inserts or replaces the camera with the same name.
    pub fn upsert(&mut self, camera: Camera) {
        match self.cameras.iter_mut().find(|c| c.name == camera.name) {
            Some(c) => *c = camera,
            None => self.cameras.push(camera),
        }
    }

    pub fn from_json(path: &Path, text: &str) -> Result<Self> {
        let file: JsonFile = parse_json(path, text)?;
        Ok(Self { cameras: file.cameras.into_iter().map(Camera::from).collect() })
    }

    pub fn to_json(&self) -> String {
        let file = JsonFile { cameras: self.cameras.iter().map(JsonCamera::from).collect() };
        serde_json::to_string_pretty(&file).expect("calibration serialises") + "\n"
    }

    pub fn from_anipose(path: &Path, text: &str) -> Result<Self> {
        let table: toml::Table = parse_toml(path, text)?;
        let mut keyed: Vec<(usize, String)> = table
            .keys()
            .filter_map(|k| k.strip_prefix("cam_").and_then(|n| n.parse().ok()).map(|n| (n, k.clone())))
            .collect();
        keyed.sort();
        if keyed.is_empty() {
            return Err(Error::invalid(path, "cam_0", "no [cam_N] tables: not an Anipose calibration file"));
        }
        let mut cameras = Vec::new();
        for (_, key) in keyed {
            let value = table[&key].clone();
            let cam: AniposeCamera = value
                .try_into()
                .map_err(|e: toml::de::Error| Error::invalid(path, format!("[{key}]"), e.message().to_string()))?;
            let model = if cam.fisheye { LensModel::Fisheye } else { LensModel::Standard };
            cameras.push(Camera::from(JsonCamera {
                name: cam.name,
                width: cam.size[0],
                height: cam.size[1],
                k: cam.matrix,
                dist: cam.distortions,
                model,
                rvec: cam.rotation,
                tvec: cam.translation,
            }));
        }
        Ok(Self { cameras })
    }

    pub fn to_anipose(&self) -> String {
        let mut table = toml::Table::new();
        for (i, c) in self.cameras.iter().enumerate() {
            let j = JsonCamera::from(c);
            let cam = AniposeCamera {
                name: c.name.clone(),
                size: [c.width, c.height],
                matrix: j.k,
                distortions: c.dist.clone(),
                rotation: j.rvec,
                translation: j.tvec,
                fisheye: c.model == LensModel::Fisheye,
            };
            table.insert(format!("cam_{i}"), toml::Value::try_from(cam).expect("camera serialises"));
        }
        let mut meta = toml::Table::new();
        meta.insert("adjusted".into(), toml::Value::Boolean(false));
        table.insert("metadata".into(), toml::Value::Table(meta));
        toml::to_string(&table).expect("calibration serialises")
    }

    pub fn from_opencv_yaml(path: &Path, text: &str) -> Result<Self> {
        let fs_err = |e: opencv::Error| {
            Error::parse(path, "file", format!("not a readable OpenCV FileStorage file: {}", e.message))
        };
        check_filestorage_yaml_layout(path, text)?;
        let fs = FileStorage::new(text, FileStorage_Mode::READ as i32 | FileStorage_Mode::MEMORY as i32, "")
            .map_err(fs_err)?;
        let read_mat = |key: &str| -> Result<Option<Mat>> {
            let node = fs.get(key).map_err(fs_err)?;
            if node.empty().map_err(fs_err)? {
                return Ok(None);
            }
            check_matrix_header(path, key, &node)?;
            Ok(Some(node.mat().map_err(|e| Error::invalid(path, key, format!("is not a matrix: {}", e.message)))?))
        };
        let read_int = |key: &str| -> Result<Option<i32>> {
            let node = fs.get(key).map_err(fs_err)?;
            if node.empty().map_err(fs_err)? {
                return Ok(None);
            }
            Ok(Some(node.to_i32().map_err(fs_err)?))
        };
        let values = |key: &str, m: &Mat| -> Result<Vec<f64>> {
            let mut f = Mat::default();
            m.convert_to(&mut f, opencv::core::CV_64F, 1.0, 0.0).map_err(fs_err)?;
            let n = f.total() as i32;
            (0..n).map(|i| f.at::<f64>(i).copied().map_err(|e| Error::invalid(path, key, e.message))).collect()
        };
        let k = read_mat("camera_matrix")?.ok_or_else(|| Error::invalid(path, "camera_matrix", "missing"))?;
        let kv = values("camera_matrix", &k)?;
        if kv.len() != 9 {
            return Err(Error::invalid(path, "camera_matrix", format!("must be 3×3, has {} values", kv.len())));
        }
        let dist = match read_mat("distortion_coefficients")? {
            Some(m) => values("distortion_coefficients", &m)?,
            None => Vec::new(),
        };
        let width = read_int("image_width")?.ok_or_else(|| Error::invalid(path, "image_width", "missing"))?;
        let height = read_int("image_height")?.ok_or_else(|| Error::invalid(path, "image_height", "missing"))?;
        if width <= 0 || height <= 0 {
            return Err(Error::invalid(path, "image_width/image_height", "must be positive"));
        }
        let vec3 = |key: &str| -> Result<[f64; 3]> {
            match read_mat(key)? {
                Some(m) => {
                    let v = values(key, &m)?;
                    if v.len() != 3 {
                        return Err(Error::invalid(path, key, "must have 3 values"));
                    }
                    Ok([v[0], v[1], v[2]])
                }
                None => Ok([0.0; 3]),
            }
        };
        let fisheye = {
            let node = fs.get("model").map_err(fs_err)?;
            !node.empty().map_err(fs_err)? && node.to_string().map_err(fs_err)? == "fisheye"
        };
        let name = {
            let node = fs.get("camera_name").map_err(fs_err)?;
            if node.empty().map_err(fs_err)? {
                path.file_stem().unwrap_or_default().to_string_lossy().to_string()
            } else {
                node.to_string().map_err(fs_err)?
            }
        };
        let km = [[kv[0], kv[1], kv[2]], [kv[3], kv[4], kv[5]], [kv[6], kv[7], kv[8]]];
        let model = if fisheye { LensModel::Fisheye } else { LensModel::Standard };
        let (rvec, tvec) = (vec3("rvec")?, vec3("tvec")?);
        let camera = JsonCamera { name, width: width as u32, height: height as u32, k: km, dist, model, rvec, tvec };
        Ok(Self { cameras: vec![Camera::from(camera)] })
    }

    /// OpenCV FileStorage YAML of a single camera (OpenCV's own calibration sample layout).
    pub fn to_opencv_yaml(&self, path: &Path) -> Result<String> {
        let [c] = self.cameras.as_slice() else {
            return Err(Error::Usage(format!(
                "an OpenCV YAML file holds one camera; this calibration has {} — write JSON or Anipose TOML instead ({})",
                self.cameras.len(),
                path.display()
            )));
        };
        let mat = |rows: usize, cols: usize, v: &[f64]| -> String {
            let data: Vec<String> = v.iter().map(|x| format!("{x:.17e}")).collect();
            format!("!!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d\n   data: [ {} ]\n", data.join(", "))
        };
        let k: Vec<f64> = (0..3).flat_map(|r| (0..3).map(move |cc| (r, cc))).map(|(r, cc)| c.k[(r, cc)]).collect();
        let mut out = String::from("%YAML:1.0\n---\n");
        out += &format!("camera_name: \"{}\"\n", c.name.replace('"', "'"));
        out += &format!("image_width: {}\nimage_height: {}\n", c.width, c.height);
        out += &format!("model: {}\n", if c.model == LensModel::Fisheye { "fisheye" } else { "standard" });
        out += &format!("camera_matrix: {}", mat(3, 3, &k));
        out += &format!("distortion_coefficients: {}", mat(c.dist.len(), 1, &c.dist));
        out += &format!("rvec: {}", mat(3, 1, c.rvec.as_slice()));
        out += &format!("tvec: {}", mat(3, 1, c.tvec.as_slice()));
        Ok(out)
    }

    /// Cameras by name.
    pub fn by_name(&self) -> BTreeMap<&str, &Camera> {
        self.cameras.iter().map(|c| (c.name.as_str(), c)).collect()
    }
}

/// Checks that YAML text has the layout OpenCV's FileStorage writes (a `%YAML` first line, `---`
/// document markers alone on their line, and every unindented line a `key:`) before OpenCV's
/// parser sees it: OpenCV 4.6's YAML reader never returns on some malformed text (found by
/// fuzzing: `%YAML:1.0`, `----x`, then two lines without a colon). XML and JSON FileStorage text
/// (first character `<` or `{`) is left to OpenCV.
fn check_filestorage_yaml_layout(path: &Path, text: &str) -> Result<()> {
    let body = text.trim_start_matches('\u{feff}');
    if body.trim_start().starts_with(['<', '{']) {
        return Ok(());
    }
    let bad = |n: usize, message: &str| Err(Error::parse(path, format!("line {n}"), message.to_string()));
    for (i, line) in body.lines().enumerate() {
        let n = i + 1;
        let line = line.trim_end();
        if i == 0 {
            if !line.starts_with("%YAML") {
                return bad(n, "an OpenCV FileStorage YAML file starts with a %YAML:1.0 line");
            }
            continue;
        }
        if line.is_empty() || line.trim_start().starts_with('#') {
            continue;
        }
        if line.starts_with("---") || line.starts_with("...") {
            if line == "---" || line == "..." {
                continue;
            }
            return bad(n, "a document marker (--- or ...) must stand alone on its line");
        }
        if line.starts_with([' ', '\t']) {
            continue;
        }
        let key = line.split_once(':').map(|(k, _)| k.trim_end());
        let is_key = key.is_some_and(|k| {
            let k = k.trim_matches('"');
            !k.is_empty() && k.chars().all(|c| c.is_alphanumeric() || matches!(c, '_' | '-' | '.'))
        });
        if !is_key {
            return bad(n, "expected `key: value` (an OpenCV FileStorage YAML map entry)");
        }
    }
    Ok(())
}

/// The most rows or columns a calibration matrix of a FileStorage file may declare (K is 3 × 3,
/// distortion at most 14 coefficients).
const MAX_MATRIX_DIM: i32 = 64;

/// Checks an `!!opencv-matrix` node's `rows`, `cols` and `dt` against its `data` before OpenCV
/// reads it: OpenCV allocates `rows × cols` first (a damaged `cols: x1` reads as 2³¹ − 1 and asks
/// for tens of gigabytes) and only then compares with the data.
fn check_matrix_header(path: &Path, key: &str, node: &opencv::core::FileNode) -> Result<()> {
    use opencv::core::FileNodeTraitConst;
    let fs_err = |e: opencv::Error| Error::invalid(path, key, e.message);
    let not_matrix = || {
        Error::invalid(path, key, "is not an OpenCV matrix (a map with whole-number rows and cols, dt and a data list)")
    };
    if !node.is_map().map_err(fs_err)? {
        return Err(not_matrix());
    }
    let int = |name: &str| -> Result<i32> {
        let n = node.get(name).map_err(fs_err)?;
        if !n.is_int().map_err(fs_err)? {
            return Err(not_matrix());
        }
        n.to_i32().map_err(fs_err)
    };
    let (rows, cols) = (int("rows")?, int("cols")?);
    if !(0..=MAX_MATRIX_DIM).contains(&rows) || !(0..=MAX_MATRIX_DIM).contains(&cols) {
        return Err(Error::invalid(
            path,
            key,
            format!("declares {rows} × {cols}; a calibration matrix has at most {MAX_MATRIX_DIM} rows and columns"),
        ));
    }
    let dt = node.get("dt").map_err(fs_err)?;
    if !dt.is_string().map_err(fs_err)? {
        return Err(not_matrix());
    }
    // `dt` is an element type such as `d`, `f` or `3d` (leading digits: channels).
    let dt = dt.to_string().map_err(fs_err)?;
    let digits: String = dt.chars().take_while(|c| c.is_ascii_digit()).collect();
    let channels: usize = if digits.is_empty() { 1 } else { digits.parse().unwrap_or(usize::MAX) };
    if !(1..=4).contains(&channels) || dt.len() != digits.len() + 1 {
        return Err(Error::invalid(path, format!("{key}.dt"), format!("'{dt}' is not an element type such as d or f")));
    }
    let data = node.get("data").map_err(fs_err)?;
    let values = if data.is_seq().map_err(fs_err)? { data.size().map_err(fs_err)? } else { 0 };
    let expected = rows as usize * cols as usize * channels;
    if values != expected {
        return Err(Error::invalid(
            path,
            format!("{key}.data"),
            format!("has {values} values; {rows} × {cols} × {channels} channel(s) need {expected}"),
        ));
    }
    Ok(())
}

fn extension(path: &Path) -> String {
    path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase()
}

fn unknown_format(path: &Path, ext: &str) -> Error {
    Error::Usage(format!(
        "unknown calibration format '.{ext}': use .json (aviary), .toml (Anipose) or .yml (OpenCV) ({})",
        path.display()
    ))
}
