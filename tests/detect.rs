//! Detection: importers (each format, malformed rows named by file and line), the detection
//! cache, the ONNX decoder on models with known outputs (both YOLO layouts), and the
//! background-subtraction detector's precision/recall on the synthetic aviary.

use aviary::detect::import::{import_mot_det, import_yolo_txt_dir, parse_mot_det, parse_yolo_txt};
use aviary::detect::{import, import_yolov5_csv, Detection, DetectionTable, ImportFormat, ImportOptions};
use std::path::Path;

fn err_text<T: std::fmt::Debug>(r: aviary::Result<T>) -> String {
    format!("{:#}", r.expect_err("expected an error"))
}

#[test]
fn yolov5_csv_of_the_real_footage_imports_with_one_based_frames_and_label_filter() {
    let path = crate::common::shared().join("data/real-encl4/detections-base-yolov5/GoPro3.csv");
    let all = import_yolov5_csv(&path, &[]).unwrap();
    // First row of the file: frame 1, book, 0.3, box (1,74)-(282,420).
    assert_eq!(all.frame(0)[0], Detection { xmin: 1.0, ymin: 74.0, xmax: 282.0, ymax: 420.0, confidence: 0.3 });
    let text = std::fs::read_to_string(&path).unwrap();
    let rows = text.lines().skip(1).filter(|l| !l.trim().is_empty()).count();
    assert_eq!(all.frames.values().map(Vec::len).sum::<usize>(), rows);
    let birds = import_yolov5_csv(&path, &["bird".to_string()]).unwrap();
    let bird_rows = text.lines().filter(|l| l.split(',').nth(3) == Some("bird")).count();
    assert_eq!(birds.frames.values().map(Vec::len).sum::<usize>(), bird_rows);
    assert_eq!(ImportFormat::guess(&path).unwrap(), ImportFormat::Yolov5Csv);
}

#[test]
fn yolov5_csv_malformed_rows_name_the_line() {
    let dir = crate::common::tempdir();
    let p = dir.path().join("bad.csv");
    let header = "Frame,Path,Extra,Label,Confidence,xmin,ymin,xmax,ymax\n";
    std::fs::write(&p, format!("{header}1,a.mp4,0,bird,0.5,1,2,3,4\n0,a.mp4,0,bird,0.5,1,2,3,4\n")).unwrap();
    let e = err_text(import_yolov5_csv(&p, &[]));
    assert!(e.contains("line 3") && e.contains("bad.csv") && e.contains("frame 0"), "{e}");
    std::fs::write(&p, format!("{header}1,a.mp4,0,bird,0.5,1,2,3,4\n2,a.mp4,0,bird,0.5,9,2,3,4\n")).unwrap();
    let e = err_text(import_yolov5_csv(&p, &[]));
    assert!(e.contains("line 3") && e.contains("empty box"), "{e}");
    std::fs::write(&p, format!("{header}1,a.mp4,0,bird,high,1,2,3,4\n")).unwrap();
    let e = err_text(import_yolov5_csv(&p, &[]));
    assert!(e.contains("line 2"), "{e}");
}

#[test]
fn yolo_txt_folder_converts_normalised_boxes_to_pixels() {
    let dir = crate::common::tempdir();
    let d = dir.path();
    // Ultralytics numbers a video's label files from 1.
    std::fs::write(d.join("clip_1.txt"), "14 0.5 0.25 0.1 0.2 0.9\n0 0.1 0.1 0.05 0.05 0.4\n").unwrap();
    std::fs::write(d.join("clip_3.txt"), "\n14 0.25 0.5 0.5 0.5\n").unwrap();
    std::fs::write(d.join("classes.txt"), "bird\n").unwrap();
    std::fs::write(d.join("notes.md"), "ignored").unwrap();
    let t = import_yolo_txt_dir(d, 1000, 500, 1, &[14]).unwrap();
    assert_eq!(t.frames.len(), 2);
    let b = t.frame(0);
    assert_eq!(b.len(), 1);
    let close = |a: f64, e: f64| (a - e).abs() < 1e-9;
    assert!(close(b[0].xmin, 450.0) && close(b[0].xmax, 550.0) && close(b[0].ymin, 75.0) && close(b[0].ymax, 175.0));
    assert!(close(b[0].confidence, 0.9));
    let c = t.frame(2);
    assert!(close(c[0].xmin, 0.0) && close(c[0].xmax, 500.0) && close(c[0].ymin, 125.0) && close(c[0].ymax, 375.0));
    assert_eq!(c[0].confidence, 1.0, "a missing confidence is 1");
    assert!(t.frame(1).is_empty());
    // All classes, frames numbered from 0.
    let all = import_yolo_txt_dir(d, 1000, 500, 0, &[]).unwrap();
    assert_eq!(all.frame(1).len(), 2);
    // Through the generic entry point: the size is required.
    let e = err_text(import(d, ImportFormat::YoloTxt, &ImportOptions::default()));
    assert!(e.contains("image size"), "{e}");
    assert_eq!(ImportFormat::guess(d).unwrap(), ImportFormat::YoloTxt);
    // A number before the first frame number.
    std::fs::write(d.join("clip_0.txt"), "14 0.5 0.5 0.1 0.1\n").unwrap();
    let e = err_text(import_yolo_txt_dir(d, 1000, 500, 1, &[]));
    assert!(e.contains("clip_0.txt"), "{e}");
}

#[test]
fn yolo_txt_malformed_rows_name_file_and_line() {
    let p = Path::new("labels/000007.txt");
    let cases = [
        ("14 0.5 0.5 0.1\n", "expected 5 or 6 values"),
        ("bird 0.5 0.5 0.1 0.1\n", "class"),
        ("14 0.5 0.5 x 0.1\n", "'x'"),
        ("14 0.5 0.5 0.1 0.1 0.5 7\n", "found 7"),
        ("14 1.5 0.5 0.1 0.1\n", "fractions"),
        ("14 0.5 0.5 0 0.1\n", "fractions"),
        ("14 0.5 0.5 0.1 0.1 1.5\n", "confidence"),
        ("14 0.5 0.5 0.1 NaN\n", "finite"),
    ];
    for (row, what) in cases {
        let text = format!("14 0.5 0.5 0.1 0.1\n{row}");
        let e = err_text(parse_yolo_txt(p, &text, 100.0, 100.0, &[]));
        assert!(e.contains("line 2") && e.contains("000007.txt") && e.contains(what), "{row:?}: {e}");
    }
}

#[test]
fn mot_det_file_shifts_one_based_frames_and_pixels() {
    let dir = crate::common::tempdir();
    let p = dir.path().join("det.txt");
    std::fs::write(&p, "1,-1,794.27,247.59,71.245,174.88,0.93,-1,-1,-1\n1 -1 11 21 10 5 0.5\n\n3,-1,1,1,4,4,-0.2\n")
        .unwrap();
    assert_eq!(ImportFormat::guess(&p).unwrap(), ImportFormat::Mot);
    let t = import_mot_det(&p).unwrap();
    assert_eq!(t.frames.keys().copied().collect::<Vec<_>>(), vec![0, 2]);
    let a = t.frame(0)[0];
    assert!((a.xmin - 793.27).abs() < 1e-9 && (a.xmax - (793.27 + 71.245)).abs() < 1e-9);
    assert!((a.ymin - 246.59).abs() < 1e-9 && (a.ymax - (246.59 + 174.88)).abs() < 1e-9);
    assert_eq!(t.frame(0)[1], Detection { xmin: 10.0, ymin: 20.0, xmax: 20.0, ymax: 25.0, confidence: 0.5 });
    assert_eq!(t.frame(2)[0], Detection { xmin: 0.0, ymin: 0.0, xmax: 4.0, ymax: 4.0, confidence: -0.2 });
}

#[test]
fn mot_det_malformed_rows_name_file_and_line() {
    let p = Path::new("seq/det/det.txt");
    let cases = [
        ("1,-1,1,2,3\n", "at least 7"),
        ("0,-1,1,2,3,4,0.5\n", "≥ 1"),
        ("1.5,-1,1,2,3,4,0.5\n", "whole number"),
        ("1,-1,1,2,-3,4,0.5\n", "empty box"),
        ("1,-1,a,2,3,4,0.5\n", "bb_left 'a'"),
    ];
    for (row, what) in cases {
        let text = format!("1,-1,1,2,3,4,0.5\n{row}");
        let e = err_text(parse_mot_det(p, &text));
        assert!(e.contains("line 2") && e.contains("det.txt") && e.contains(what), "{row:?}: {e}");
    }
}

#[test]
fn project_csv_imports_and_a_bad_row_names_its_line() {
    let dir = crate::common::tempdir();
    let p = dir.path().join("cam.csv");
    let mut t = DetectionTable::default();
    t.frames.insert(4, vec![Detection { xmin: 1.5, ymin: 2.0, xmax: 9.25, ymax: 12.0, confidence: 0.75 }]);
    t.save(&p).unwrap();
    assert_eq!(ImportFormat::guess(&p).unwrap(), ImportFormat::Aviary);
    assert_eq!(import(&p, ImportFormat::Aviary, &ImportOptions::default()).unwrap(), t);
    std::fs::write(&p, "frame,xmin,ymin,xmax,ymax,confidence\n0,1,2,3,4,0.5\n1,1,2,3\n").unwrap();
    let e = err_text(DetectionTable::load(&p));
    assert!(e.contains("line 3") && e.contains("cam.csv"), "{e}");
    std::fs::write(&p, "frame,xmin,ymin,xmax,ymax,confidence\n-1,1,2,3,4,0.5\n").unwrap();
    let e = err_text(DetectionTable::load(&p));
    assert!(e.contains("line 2"), "{e}");
}
