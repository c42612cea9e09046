//! Calibration interchange: aviary JSON, Anipose TOML, OpenCV YAML — read, written, and refused.

use crate::common::{calib_ref, enclosure_rig, shared, tempdir};
use aviary::calib::CalibrationSet;
use aviary::geometry::LensModel;

fn assert_same(a: &CalibrationSet, b: &CalibrationSet) {
    assert_eq!(a.cameras.len(), b.cameras.len());
    for (x, y) in a.cameras.iter().zip(&b.cameras) {
        assert_eq!(x.name, y.name);
        assert_eq!((x.width, x.height, x.model), (y.width, y.height, y.model));
        assert!((x.k - y.k).abs().max() < 1e-12);
        assert!((x.rvec - y.rvec).norm() < 1e-12 && (x.tvec - y.tvec).norm() < 1e-12);
        assert_eq!(x.dist.len(), y.dist.len());
        assert!(x.dist.iter().zip(&y.dist).all(|(p, q)| (p - q).abs() < 1e-12));
    }
}

#[test]
fn reads_the_real_anipose_file() {
    let set = CalibrationSet::load(&shared().join("reference/anipose/calibration_7cam.toml")).unwrap();
    assert_eq!(set.cameras.len(), 7);
    let c0 = &set.cameras[0];
    assert_eq!(c0.name, "cam088");
    assert_eq!((c0.width, c0.height), (1440, 1080));
    assert!((c0.k[(0, 0)] - 1852.4059883563652).abs() < 1e-9);
    assert!((c0.dist[0] + 0.03617269969805811).abs() < 1e-12);
    assert!((c0.tvec.z + 18.17036813575914).abs() < 1e-9);
    assert_eq!(set.cameras[6].name, "cam746");
}

#[test]
fn every_format_round_trips() {
    let dir = tempdir();
    for model in [LensModel::Standard, LensModel::Fisheye] {
        let set = CalibrationSet { cameras: enclosure_rig(model) };
        for ext in ["json", "toml"] {
            let path = dir.path().join(format!("cal.{ext}"));
            set.save(&path).unwrap();
            assert_same(&set, &CalibrationSet::load(&path).unwrap());
        }
        let one = CalibrationSet { cameras: vec![set.cameras[2].clone()] };
        let path = dir.path().join("cam.yml");
        one.save(&path).unwrap();
        assert_same(&one, &CalibrationSet::load(&path).unwrap());
        // More than one camera cannot go to one OpenCV YAML file.
        assert!(set.save(&dir.path().join("all.yml")).unwrap_err().to_string().contains("one camera"));
    }
}

#[test]
fn reads_opencv_sample_yaml() {
    let set = CalibrationSet::load(&calib_ref().join("images/left_intrinsics.yml")).unwrap();
    let c = &set.cameras[0];
    assert_eq!((c.width, c.height), (640, 480));
    assert!((c.k[(0, 0)] - 535.915_733_961_632).abs() < 1e-9);
    assert!((c.k[(1, 2)] - 235.570_829_097_881_73).abs() < 1e-9);
    assert_eq!(c.dist.len(), 5);
    assert!((c.dist[4] - 0.238_391_530_808_784_86).abs() < 1e-12);
}

#[test]
fn malformed_json_names_line_and_column() {
    let dir = tempdir();
    let path = dir.path().join("calibration.json");
    std::fs::write(&path, "{\n  \"cameras\": [\n    {\"name\": \"a\", \"width\": 10,,}\n  ]\n}\n").unwrap();
    let err = CalibrationSet::load(&path).unwrap_err().to_string();
    assert!(err.contains("line 3"), "{err}");
    assert!(err.contains("calibration.json"), "{err}");
}

#[test]
fn nan_and_singular_k_are_refused_with_the_field() {
    let dir = tempdir();
    let path = dir.path().join("calibration.json");
    let set = CalibrationSet { cameras: enclosure_rig(LensModel::Standard) };
    let good = set.to_json();
    // NaN is not JSON; a huge exponent that would overflow to infinity is refused where it stands.
    std::fs::write(&path, good.replacen("700.0", "1e999", 1)).unwrap();
    let err = CalibrationSet::load(&path).unwrap_err().to_string();
    assert!(err.contains("line 9") && err.contains("out of range"), "{err}");
    std::fs::write(&path, good.replacen("700.0", "0.0", 1)).unwrap();
    let err = CalibrationSet::load(&path).unwrap_err().to_string();
    assert!(err.contains("not invertible"), "{err}");
    // NaN in an Anipose TOML (TOML has nan).
    let toml_path = dir.path().join("calibration.toml");
    std::fs::write(&toml_path, set.to_anipose().replacen("-0.25", "nan", 1)).unwrap();
    let err = CalibrationSet::load(&toml_path).unwrap_err().to_string();
    assert!(err.contains("dist") && err.contains("NaN"), "{err}");
}

#[test]
fn duplicate_camera_names_and_unknown_extension_are_refused() {
    let dir = tempdir();
    let mut cams = enclosure_rig(LensModel::Standard);
    cams[1].name = cams[0].name.clone();
    let path = dir.path().join("c.json");
    std::fs::write(&path, CalibrationSet { cameras: cams }.to_json()).unwrap();
    assert!(CalibrationSet::load(&path).unwrap_err().to_string().contains("duplicate camera name"));
    std::fs::write(dir.path().join("c.txt"), "x").unwrap();
    assert!(CalibrationSet::load(&dir.path().join("c.txt"))
        .unwrap_err()
        .to_string()
        .contains("unknown calibration format"));
}
