//! Fuzzes MOTChallenge box files read by `aviary eval` (tracker output and ground truth).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = Path::new("gt.txt");
    let _ = aviary::eval::input::parse_mot_boxes(path, text, true);
    let _ = aviary::eval::input::parse_mot_boxes(path, text, false);
    let _ = aviary::eval::input::looks_like_boxes(text);
});
