//! Fuzzes a batch'\''s `manifest.json` (parse and the chunk-range checks of `Batch::open`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(manifest) = aviary::batch::manifest::Manifest::parse(Path::new("manifest.json"), text) else { return };
    for chunk in &manifest.chunks {
        let _ = chunk.frames_arg();
    }
});
