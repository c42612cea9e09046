//! Fuzzes Anipose calibration TOML (parse and camera validation, as `CalibrationSet::load`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = aviary::calib::CalibrationSet::parse(Path::new("calibration.toml"), text);
});
