//! Fuzzes one YOLO txt label file (`class cx cy w h [conf]`), all classes and one class.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = Path::new("000012.txt");
    let _ = aviary::detect::import::parse_yolo_txt(path, text, 1920.0, 1080.0, &[]);
    let _ = aviary::detect::import::parse_yolo_txt(path, text, 1.0, 1.0, &[0]);
});
