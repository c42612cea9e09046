//! Hand corrections of identities (swap, merge, split, delete) applied to hand-made trajectories,
//! and their file's round trip and refusals.

use crate::common::tempdir;
use aviary::project::layout::RunLayout;
use aviary::track::corrections::{
    apply_corrections, corrections_path, export_corrected, load_corrections, save_corrections, unused_track_id,
    Correction,
};
use aviary::track::output::TrajectoryRow;

fn row(frame: i64, track_id: u64, x: f64) -> TrajectoryRow {
    TrajectoryRow { frame, track_id, x, y: 0.0, z: 1.0, vx: 0.0, vy: 0.0, vz: 0.0, n_views: 3, reproj_px: Some(0.5) }
}

/// Two birds: one flies along x from 0 (x = frame), one from 10 down (x = 10 - frame); the
/// tracker swapped their ids at frame 5. Frames 0..10.
fn swapped() -> Vec<TrajectoryRow> {
    let mut rows = Vec::new();
    for f in 0..10 {
        let (a, b) = (f as f64, 10.0 - f as f64);
        if f < 5 {
            rows.push(row(f, 1, a));
            rows.push(row(f, 2, b));
        } else {
            rows.push(row(f, 1, b));
            rows.push(row(f, 2, a));
        }
    }
    rows
}

fn track(rows: &[TrajectoryRow], id: u64) -> Vec<(i64, f64)> {
    rows.iter().filter(|r| r.track_id == id).map(|r| (r.frame, r.x)).collect()
}

#[test]
fn a_swap_from_the_switch_frame_restores_both_identities() {
    let fixed = apply_corrections(&swapped(), &[Correction::Swap { frame: 5, track_a: 1, track_b: 2 }]);
    assert_eq!(track(&fixed, 1), (0..10).map(|f| (f, f as f64)).collect::<Vec<_>>());
    assert_eq!(track(&fixed, 2), (0..10).map(|f| (f, 10.0 - f as f64)).collect::<Vec<_>>());
    assert!(fixed.windows(2).all(|w| (w[0].frame, w[0].track_id) < (w[1].frame, w[1].track_id)), "sorted");
    // Swapping twice is no change; a swap of absent ids changes nothing.
    let twice =
        [Correction::Swap { frame: 5, track_a: 1, track_b: 2 }, Correction::Swap { frame: 5, track_a: 2, track_b: 1 }];
    assert_eq!(apply_corrections(&swapped(), &twice), apply_corrections(&swapped(), &[]));
    assert_eq!(
        apply_corrections(&swapped(), &[Correction::Swap { frame: 0, track_a: 7, track_b: 8 }]),
        apply_corrections(&swapped(), &[])
    );
}

#[test]
fn split_then_merge_and_delete_a_segment() {
    // A fragmented bird: track 3 on frames 0..4, track 4 on frames 6..9 (gap at 4, 5), and a
    // frame both report (3 also at 6, a ghost).
    let mut rows: Vec<TrajectoryRow> = (0..4).map(|f| row(f, 3, f as f64)).collect();
    rows.push(row(6, 3, 99.0));
    rows.extend((6..10).map(|f| row(f, 4, f as f64)));
    let merged = apply_corrections(&rows, &[Correction::Merge { keep: 4, absorb: 3 }]);
    // Track 4's own frame-6 point stays; track 3's ghost at frame 6 is dropped.
    assert_eq!(track(&merged, 4), vec![(0, 0.0), (1, 1.0), (2, 2.0), (3, 3.0), (6, 6.0), (7, 7.0), (8, 8.0), (9, 9.0)]);
    assert!(track(&merged, 3).is_empty());
    // Split the merged track at frame 7: the new track has 7..9.
    let new_track = unused_track_id(&rows, &[]);
    assert_eq!(new_track, 5);
    let list = vec![Correction::Merge { keep: 4, absorb: 3 }, Correction::Split { track: 4, frame: 7, new_track }];
    let split = apply_corrections(&rows, &list);
    assert_eq!(track(&split, 5), vec![(7, 7.0), (8, 8.0), (9, 9.0)]);
    assert_eq!(track(&split, 4).len(), 5);
    assert_eq!(unused_track_id(&rows, &list), 6);
    // Delete frames 1..=2 of track 4.
    let mut list = list;
    list.push(Correction::DeleteSegment { track: 4, first_frame: 1, last_frame: 2 });
    let deleted = apply_corrections(&rows, &list);
    assert_eq!(track(&deleted, 4), vec![(0, 0.0), (3, 3.0), (6, 6.0)]);
    assert_eq!(deleted.len(), rows.len() - 1 - 2);
}

#[test]
fn corrections_round_trip_atomically_export_and_refuse_bad_files() {
    let dir = tempdir();
    let run = RunLayout::new(dir.path());
    let path = corrections_path(&run);
    assert!(load_corrections(&path).unwrap().is_empty(), "no file: no corrections");
    let list = vec![
        Correction::Swap { frame: 5, track_a: 1, track_b: 2 },
        Correction::Merge { keep: 1, absorb: 9 },
        Correction::Split { track: 2, frame: 8, new_track: 10 },
        Correction::DeleteSegment { track: 1, first_frame: 0, last_frame: 0 },
    ];
    save_corrections(&path, &list).unwrap();
    assert_eq!(load_corrections(&path).unwrap(), list);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains("\"action\": \"swap\"") && text.contains("\"version\": 1"), "{text}");
    // No temporary file is left next to it.
    let names: Vec<String> =
        std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().to_string()).collect();
    assert_eq!(names, vec!["corrections.json".to_string()]);
    // Export applies them.
    let out = export_corrected(&run, &swapped(), &list[..1]).unwrap();
    let back: Vec<TrajectoryRow> = aviary::io::read_csv(&out).unwrap();
    assert_eq!(back, apply_corrections(&swapped(), &list[..1]));
    // A bad file names itself and the problem.
    std::fs::write(&path, "{\"version\": 1, \"corrections\": [{\"action\": \"teleport\"}]}").unwrap();
    let err = load_corrections(&path).unwrap_err().to_string();
    assert!(err.contains("corrections.json") && err.contains("teleport"), "{err}");
    std::fs::write(&path, "{\"version\": 7, \"corrections\": []}").unwrap();
    let err = load_corrections(&path).unwrap_err().to_string();
    assert!(err.contains("newer") && err.contains("version 7"), "{err}");
}
