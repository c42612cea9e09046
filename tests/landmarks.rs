//! Bounded Voronoi diagrams of landmarks: cells tile the image, each pixel's owner is its nearest
//! landmark, and bad landmark sets are refused clearly.

use aviary::landmarks::voronoi::{convex_contains, polygon_area};
use aviary::landmarks::{BoundedVoronoi, Landmark2d};
use proptest::prelude::*;

fn lm(name: &str, x: f64, y: f64) -> Landmark2d {
    Landmark2d { name: name.into(), x_px: x, y_px: y }
}

fn brute_nearest(lms: &[Landmark2d], x: f64, y: f64) -> (usize, f64, f64) {
    let mut d: Vec<(usize, f64)> = lms.iter().enumerate().map(|(i, l)| (i, (l.x_px - x).hypot(l.y_px - y))).collect();
    d.sort_by(|a, b| a.1.total_cmp(&b.1));
    (d[0].0, d[0].1, d.get(1).map(|s| s.1).unwrap_or(f64::INFINITY))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn cells_tile_the_image_and_owners_are_nearest(
        pts in prop::collection::vec((0.0f64..1920.0, 0.0f64..1080.0), 1..40),
        probes in prop::collection::vec((0.0f64..1920.0, 0.0f64..1080.0), 50),
    ) {
        // Drop near-duplicates: they are refused (tested separately).
        let mut lms: Vec<Landmark2d> = Vec::new();
        for (i, (x, y)) in pts.iter().enumerate() {
            if lms.iter().all(|l| (l.x_px - x).hypot(l.y_px - y) > 1e-3) {
                lms.push(lm(&format!("l{i}"), *x, *y));
            }
        }
        let v = BoundedVoronoi::new(&lms, 1920, 1080).unwrap();
        let total: f64 = v.cells().iter().map(|c| polygon_area(&c.polygon_px)).sum();
        prop_assert!((total - 1920.0 * 1080.0).abs() < 1e-3 * 1920.0 * 1080.0, "cells cover {} of {}", total, 1920.0 * 1080.0);
        for (x, y) in probes {
            let (want, d0, d1) = brute_nearest(&lms, x, y);
            if d1 - d0 < 1e-6 { continue; } // a tie: either owner is right
            prop_assert_eq!(v.nearest(x, y), Some(want));
            prop_assert!(convex_contains(&v.cells()[want].polygon_px, [x, y]), "probe ({}, {}) not inside its cell", x, y);
        }
    }
}

#[test]
fn collinear_landmarks_still_give_closed_cells() {
    let lms: Vec<_> = (0..6).map(|i| lm(&format!("bar{i}"), 100.0 + 300.0 * i as f64, 500.0)).collect();
    let v = BoundedVoronoi::new(&lms, 1920, 1080).unwrap();
    let total: f64 = v.cells().iter().map(|c| polygon_area(&c.polygon_px)).sum();
    assert!((total - 1920.0 * 1080.0).abs() < 1.0);
    assert_eq!(v.nearest_name(1010.0, 20.0), Some("bar3"));
    assert!(v.cells().iter().all(|c| c.polygon_px.len() >= 4));
}

#[test]
fn a_single_landmark_owns_the_whole_image() {
    let v = BoundedVoronoi::new(&[lm("only", 10.0, 10.0)], 640, 480).unwrap();
    assert!((polygon_area(&v.cells()[0].polygon_px) - 640.0 * 480.0).abs() < 1e-6);
    assert_eq!(v.nearest(639.0, 479.0), Some(0));
}

#[test]
fn bad_landmark_sets_are_refused() {
    let err = BoundedVoronoi::new(&[], 640, 480).unwrap_err().to_string();
    assert!(err.contains("no landmarks"), "{err}");
    let err = BoundedVoronoi::new(&[lm("a", 10.0, 10.0), lm("b", 10.0, 10.0)], 640, 480).unwrap_err().to_string();
    assert!(err.contains("same pixel") && err.contains("'a'") && err.contains("'b'"), "{err}");
    let err = BoundedVoronoi::new(&[lm("a", 10.0, 10.0), lm("a", 20.0, 10.0)], 640, 480).unwrap_err().to_string();
    assert!(err.contains("used twice"), "{err}");
    let err = BoundedVoronoi::new(&[lm("out", 700.0, 10.0)], 640, 480).unwrap_err().to_string();
    assert!(err.contains("outside") && err.contains("out"), "{err}");
    let err = BoundedVoronoi::new(&[lm("nan", f64::NAN, 10.0)], 640, 480).unwrap_err().to_string();
    assert!(err.contains("non-finite"), "{err}");
    let err = BoundedVoronoi::new(&[lm("left", -0.6, 10.0)], 640, 480).unwrap_err().to_string();
    assert!(err.contains("outside") && err.contains("'left'"), "{err}");
}

/// A landmark on the outer half of the first pixel row or column (−0.5 ≤ x < 0: inside the image
/// for the cameras, where the synthetic aviary of seed 16 put one) gets its cell like any other.
#[test]
fn a_landmark_on_the_image_s_outer_edge_owns_its_cell() {
    let v = BoundedVoronoi::new(&[lm("edge", -0.5, 464.3), lm("top", 300.0, -0.5), lm("mid", 320.0, 240.0)], 640, 480)
        .unwrap();
    assert_eq!(v.nearest_name(0.0, 464.0), Some("edge"));
    assert_eq!(v.nearest_name(300.0, 0.0), Some("top"));
    assert_eq!(v.nearest_name(320.0, 250.0), Some("mid"));
    let total: f64 = v.cells().iter().map(|c| polygon_area(&c.polygon_px)).sum();
    assert!((total - 640.0 * 480.0).abs() < 1e-6, "the cells tile the image: {total}");
}
