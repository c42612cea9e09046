//! Fuzzes a camera'\''s box annotations JSON (`annotations/<camera>.json`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = aviary::detect::dataset::Annotations::parse(Path::new("GoPro1.json"), text);
});
