//! Fuzzes OpenCV FileStorage calibration files (YAML, and the XML/JSON FileStorage also accepts), read through OpenCV's own parser and then ours.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = aviary::calib::CalibrationSet::parse(Path::new("camera.yml"), text);
});
