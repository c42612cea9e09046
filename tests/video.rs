//! Frame sources: the real encl4 clips, frame folders, and bad sources.

use crate::common::{repo, tempdir};
use aviary::project::{CameraSpec, Project};
use aviary::video::{check_sources, open_source, FrameFolder, VideoFile};
use opencv::core::{Mat, MatTraitConst, Scalar, CV_8UC3};
use opencv::prelude::*;

fn encl4() -> std::path::PathBuf {
    repo().join("projects/encl4")
}

fn same(a: &Mat, b: &Mat) -> bool {
    a.data_bytes().unwrap() == b.data_bytes().unwrap()
}

#[test]
fn real_clip_opens_with_its_frame_count_and_decodes_every_frame() {
    let mut v = VideoFile::open(&encl4().join("video/GoPro3.mp4")).unwrap();
    assert_eq!(v.info().frame_count, 100);
    assert_eq!((v.info().width, v.info().height), (1920, 1080));
    assert!((v.info().fps - 30.0).abs() < 0.01);
    assert_eq!(v.count_decodable_frames().unwrap(), 100);
}

use aviary::video::FrameSource;

#[test]
fn random_access_returns_the_same_frame_as_sequential_decoding() {
    let path = encl4().join("video/GoPro5.mp4");
    let mut seq = VideoFile::open(&path).unwrap();
    let frames: Vec<Mat> = (0..60).map(|i| seq.read(i).unwrap()).collect();
    let mut rnd = VideoFile::open(&path).unwrap();
    for &i in &[57usize, 3, 31, 0, 59, 12, 13, 45] {
        let f = rnd.read(i).unwrap();
        assert!(same(&f, &frames[i]), "frame {i} differs after a seek");
    }
    let err = rnd.read(100).unwrap_err().to_string();
    assert!(err.contains("past the end"), "{err}");
}

#[test]
fn missing_and_unreadable_videos_are_clear_errors() {
    let dir = tempdir();
    let err = open_source(&dir.path().join("nope.mp4")).err().unwrap().to_string();
    assert!(err.contains("file not found") && err.contains("nope.mp4"), "{err}");
    let junk = dir.path().join("junk.mp4");
    std::fs::write(&junk, b"this is not a video").unwrap();
    let err = open_source(&junk).err().unwrap().to_string();
    assert!(err.contains("junk.mp4"), "{err}");
}

fn write_frames(dir: &std::path::Path, numbers: &[usize]) {
    std::fs::create_dir_all(dir).unwrap();
    for &n in numbers {
        let img = Mat::new_rows_cols_with_default(48, 64, CV_8UC3, Scalar::all(n as f64)).unwrap();
        opencv::imgcodecs::imwrite_def(dir.join(format!("frame_{n:04}.png")), &img).unwrap();
    }
}

#[test]
fn frame_folders_and_patterns_read_in_order() {
    let dir = tempdir();
    write_frames(dir.path(), &[0, 1, 2, 3]);
    let mut f = FrameFolder::from_dir(dir.path()).unwrap();
    assert_eq!(f.info().frame_count, 4);
    assert_eq!(*f.read(2).unwrap().at_2d::<opencv::core::Vec3b>(0, 0).unwrap(), opencv::core::Vec3b::from([2, 2, 2]));
    let mut p = open_source(&dir.path().join("frame_%04d.png")).unwrap();
    assert_eq!(p.info().frame_count, 4);
    assert_eq!(*p.read(3).unwrap().at_2d::<opencv::core::Vec3b>(0, 0).unwrap(), opencv::core::Vec3b::from([3, 3, 3]));
}

#[test]
fn a_frame_folder_with_a_gap_is_refused() {
    let dir = tempdir();
    write_frames(dir.path(), &[0, 1, 2, 5, 6]);
    let err = FrameFolder::from_dir(dir.path()).err().unwrap().to_string();
    assert!(err.contains("gap") && err.contains("3..4"), "{err}");
    let err = open_source(&dir.path().join("frame_%04d.png")).err().unwrap().to_string();
    assert!(err.contains("gap") && err.contains("frame 3"), "{err}");
}

#[test]
fn sources_that_disagree_with_the_project_are_reported() {
    let dir = tempdir();
    write_frames(&dir.path().join("a"), &[0, 1, 2, 3, 4]);
    write_frames(&dir.path().join("b"), &[0, 1, 2]);
    let mut p = Project::create(dir.path(), "t").unwrap();
    p.spec.cameras = vec![
        CameraSpec { name: "a".into(), source: "a".into(), frame_offset: 0, fps: 30.0, width: 64, height: 48 },
        CameraSpec { name: "b".into(), source: "b".into(), frame_offset: 0, fps: 30.0, width: 640, height: 480 },
        CameraSpec {
            name: "c".into(),
            source: "missing.mp4".into(),
            frame_offset: 0,
            fps: 30.0,
            width: 64,
            height: 48,
        },
    ];
    p.save().unwrap();
    let reports = check_sources(&p);
    assert!(
        reports[0].problems.iter().any(|m| m.contains("5 synchronized frames") && m.contains("shortest camera has 3")),
        "{:?}",
        reports[0].problems
    );
    assert!(
        reports[1].problems.iter().any(|m| m.contains("64×48") && m.contains("640×480")),
        "{:?}",
        reports[1].problems
    );
    assert!(reports[2].problems.iter().any(|m| m.contains("file not found")), "{:?}", reports[2].problems);
}

#[test]
fn fps_that_disagrees_with_the_project_is_reported() {
    let mut p = Project::open(&encl4()).unwrap();
    p.spec.cameras.truncate(1);
    p.spec.cameras[0].fps = 25.0;
    p.root = encl4();
    let reports = check_sources(&p);
    assert!(
        reports[0].problems.iter().any(|m| m.contains("30.000 fps") && m.contains("25.000")),
        "{:?}",
        reports[0].problems
    );
}
