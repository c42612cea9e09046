//! Fuzzes 3D point tables: our `trajectories.csv` (`track_id`) and ground truth (`bird_id`).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let path = Path::new("trajectories.csv");
    let _ = aviary::track::output::parse_point_table(path, text, "track_id");
    let _ = aviary::track::output::parse_point_table(path, text, "bird_id");
});
