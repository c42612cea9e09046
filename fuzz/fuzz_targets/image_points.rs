//! Fuzzes the landmark and calibration-click CSV (`camera,name,x_px,y_px,state`), alone and checked against a project's cameras and names.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = Path::new("landmarks.csv");
    let _ = aviary::project::ImagePoints::parse(path, text);
    let cameras = ["GoPro1".to_string(), "GoPro2".to_string()];
    let names = ["perch-a".to_string(), "feeder".to_string()];
    let _ = aviary::project::ImagePoints::parse_for(path, text, &cameras, &names);
    let _ = aviary::project::ImagePoints::parse_for(path, text, &cameras, &[]);
});
