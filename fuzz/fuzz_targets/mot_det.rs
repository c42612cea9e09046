//! Fuzzes MOTChallenge `det.txt` detection imports and the format guess.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = Path::new("det.txt");
    let _ = aviary::detect::import::parse_mot_det(path, text);
    let _ = aviary::detect::ImportFormat::guess_text(path, text);
});
