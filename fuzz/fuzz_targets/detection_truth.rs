//! Fuzzes the synthetic detections'\'' identity truth (`frame,det_index,bird_id`) read by the detection metrics.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = aviary::detect::DetectionTruth::parse(Path::new("detections_truth.csv"), text);
});
