//! Fuzzes the known 3D points CSV (`name,x_m,y_m,z_m`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = aviary::project::points::parse_world_points(Path::new("calibration_points.csv"), text);
});
