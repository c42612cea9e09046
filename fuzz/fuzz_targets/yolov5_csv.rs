//! Fuzzes YOLOv5 `detect.py --save-csv` imports, unfiltered and filtered by label.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = Path::new("GoPro3.csv");
    let _ = aviary::detect::import::parse_yolov5_csv(path, text, &[]);
    let _ = aviary::detect::import::parse_yolov5_csv(path, text, &["bird".to_string()]);
});
