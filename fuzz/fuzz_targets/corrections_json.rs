//! Fuzzes a run's identity corrections JSON and applies what parses to a small trajectory table
//! (three tracks over ten frames), as the review view does.
#![no_main]

use aviary::track::corrections::{apply_corrections, parse_corrections, unused_track_id};
use aviary::track::output::TrajectoryRow;
use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let Ok(corrections) = parse_corrections(Path::new("corrections.json"), text) else { return };
    let rows: Vec<TrajectoryRow> = (0..10i64)
        .flat_map(|frame| {
            (1..=3u64).map(move |track_id| TrajectoryRow {
                frame,
                track_id,
                x: frame as f64,
                y: track_id as f64,
                z: 1.0,
                vx: 0.0,
                vy: 0.0,
                vz: 0.0,
                n_views: 2,
                reproj_px: Some(0.5),
            })
        })
        .collect();
    let corrected = apply_corrections(&rows, &corrections);
    let _ = unused_track_id(&corrected, &corrections);
});
