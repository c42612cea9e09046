//! Fuzzes `project.toml`: the version probe, the TOML parse and the validation of every field.
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let _ = aviary::project::Project::parse(Path::new("project.toml"), text);
});
