//! The project model: round trips, atomic writes, schema versions, and bad input.

use crate::common::tempdir;
use aviary::project::{CameraSpec, ImagePoint, ImagePoints, Project, PROJECT_FILE};

fn camera(name: &str) -> CameraSpec {
    CameraSpec {
        name: name.into(),
        source: format!("video/{name}.mp4"),
        frame_offset: 0,
        fps: 30.0,
        width: 1920,
        height: 1080,
        in_runs: true,
    }
}

#[test]
fn project_round_trips_and_leaves_no_temp_files() {
    let dir = tempdir();
    let mut p = Project::create(dir.path(), "test").unwrap();
    p.spec.cameras = vec![camera("GoPro1"), camera("GoPro2")];
    p.spec.cameras[1].frame_offset = 3;
    p.spec.landmark_names = vec!["left-bottom1".into(), "center-back3".into()];
    p.spec.params.triangulation.max_view_residual_px = 9.5;
    p.save().unwrap();
    let q = Project::open(dir.path()).unwrap();
    assert_eq!(p.spec, q.spec);
    let names: Vec<_> =
        std::fs::read_dir(dir.path()).unwrap().flatten().map(|e| e.file_name().to_string_lossy().to_string()).collect();
    assert_eq!(names, vec![PROJECT_FILE.to_string()]);
    assert!(Project::create(dir.path(), "again").is_err(), "must not overwrite an existing project");
}

#[test]
fn newer_schema_is_refused_and_the_file_left_alone() {
    let dir = tempdir();
    let path = dir.path().join(PROJECT_FILE);
    let text = "schema_version = 7\nname = \"future\"\nnew_thing = 1\n";
    std::fs::write(&path, text).unwrap();
    let err = Project::open(dir.path()).unwrap_err().to_string();
    assert!(err.contains("newer aviary") && err.contains("schema version 7"), "{err}");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), text);
}

#[test]
fn malformed_toml_names_the_line() {
    let dir = tempdir();
    std::fs::write(
        dir.path().join(PROJECT_FILE),
        "schema_version = 1\nname = \"x\"\n[[cameras]]\nname = \"a\"\nfps = thirty\n",
    )
    .unwrap();
    let err = Project::open(dir.path()).unwrap_err().to_string();
    assert!(err.contains("line 5"), "{err}");
    assert!(err.contains(PROJECT_FILE), "{err}");
}

#[test]
fn duplicate_camera_names_and_bad_fields_are_refused() {
    let dir = tempdir();
    let mut p = Project::create(dir.path(), "dup").unwrap();
    p.spec.cameras = vec![camera("A"), camera("A")];
    let err = p.save().unwrap_err().to_string();
    assert!(err.contains("duplicate camera name 'A'") && err.contains("cameras[1].name"), "{err}");
    p.spec.cameras = vec![CameraSpec { fps: 0.0, ..camera("A") }];
    assert!(p.save().unwrap_err().to_string().contains("cameras[0].fps"));
    // Unknown fields are reported rather than silently dropped.
    std::fs::write(dir.path().join(PROJECT_FILE), "schema_version = 1\nnmae = \"typo\"\n").unwrap();
    let err = Project::open(dir.path()).unwrap_err().to_string();
    assert!(err.contains("nmae"), "{err}");
    std::fs::write(dir.path().join(PROJECT_FILE), "name = \"no version\"\n").unwrap();
    assert!(Project::open(dir.path()).unwrap_err().to_string().contains("schema_version"));
}

#[test]
fn landmarks_round_trip_with_skipped_points() {
    let dir = tempdir();
    let path = dir.path().join("landmarks.csv");
    let mut lm = ImagePoints::default();
    lm.set("GoPro1", "left-bottom1", ImagePoint::Placed { x_px: 10.5, y_px: 20.25 });
    lm.set("GoPro1", "center-back3", ImagePoint::Skipped);
    lm.set("GoPro3", "left-bottom1", ImagePoint::Placed { x_px: 1900.0, y_px: 5.0 });
    lm.save(&path).unwrap();
    assert_eq!(ImagePoints::load(&path).unwrap(), lm);
    assert_eq!(lm.placed("GoPro1").len(), 1);
}

#[test]
fn bad_landmark_rows_name_the_line() {
    let dir = tempdir();
    let path = dir.path().join("landmarks.csv");
    std::fs::write(&path, "camera,name,x_px,y_px,state\nA,p1,1,2,placed\nA,p2,,3,placed\n").unwrap();
    let err = ImagePoints::load(&path).unwrap_err().to_string();
    assert!(err.contains("line 3") && err.contains("landmarks.csv"), "{err}");
    std::fs::write(&path, "camera,name,x_px,y_px,state\nA,p1,1,2,placed\nA,p1,5,6,placed\n").unwrap();
    assert!(ImagePoints::load(&path).unwrap_err().to_string().contains("twice"));
    std::fs::write(&path, "camera,name,x_px,y_px,state\nA,p1,one,2,placed\n").unwrap();
    let err = ImagePoints::load(&path).unwrap_err().to_string();
    assert!(err.contains("line 2"), "{err}");
}

#[test]
fn atomic_write_replaces_whole_files() {
    let dir = tempdir();
    let path = dir.path().join("f.txt");
    aviary::io::write_atomic(&path, b"old").unwrap();
    aviary::io::write_atomic(&path, b"new content").unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), b"new content");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}
