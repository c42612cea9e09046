//! Fuzzes the project'\''s own detection CSV (`frame,xmin,ymin,xmax,ymax,confidence`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = aviary::detect::DetectionTable::parse(Path::new("detections.csv"), text);
});
