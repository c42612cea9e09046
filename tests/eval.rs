//! Tracking metrics against the reference tools: every number py-motmetrics 1.4.0 and TrackEval
//! computed for their own unit-test cases (../shared/reference/mot), for TUD-Campus, and for a
//! seeded 3D point case (tests/data/mot, made by tests/data/mot/make_reference.py), to 1e-9.

use crate::common::{repo, shared, tempdir};
use aviary::eval::{
    clear::trackeval_clear, evaluate_boxes, evaluate_points, hota::hota, identity::trackeval_identity, read_mot_boxes,
    DistanceFrame, MotAccumulator, MotEventKind, SimilarityFrame, SimilaritySequence,
};
use aviary::track::output::read_point_table;
use serde_json::Value;
use std::path::PathBuf;
use std::process::Command;

const TOL: f64 = 1e-9;

fn mot_ref() -> PathBuf {
    shared().join("reference/mot")
}

fn load(path: &std::path::Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))).unwrap()
}

/// An expected value: a number, null (NaN) or "-inf"/"inf".
fn expected_number(v: &Value) -> f64 {
    match v {
        Value::Null => f64::NAN,
        Value::Number(n) => n.as_f64().unwrap(),
        Value::String(s) if s == "-inf" => f64::NEG_INFINITY,
        Value::String(s) if s == "inf" => f64::INFINITY,
        other => panic!("unexpected value {other}"),
    }
}

fn actual_number(v: &Value) -> f64 {
    match v {
        Value::Null => f64::NAN, // serde_json writes NaN and ±inf as null
        Value::Number(n) => n.as_f64().unwrap(),
        other => panic!("not a number: {other}"),
    }
}

fn close(a: f64, e: f64) -> bool {
    (a.is_nan() && e.is_nan()) || a == e || (a - e).abs() <= TOL
}

/// Compares every expected field; returns the mismatches as text.
fn compare(case: &str, expected: &serde_json::Map<String, Value>, actual: impl Fn(&str) -> Option<f64>) -> Vec<String> {
    let mut bad = Vec::new();
    for (key, e) in expected {
        let e = expected_number(e);
        match actual(key) {
            Some(a) if close(a, e) => {}
            Some(a) => bad.push(format!("{case} {key}: got {a}, expected {e}")),
            None => bad.push(format!("{case} {key}: not computed")),
        }
    }
    bad
}

fn mot_frames(case: &Value) -> Vec<DistanceFrame> {
    case["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            let ids = |k: &str| f[k].as_array().unwrap().iter().map(|v| v.as_f64().unwrap() as u64).collect::<Vec<_>>();
            let (gt_ids, pred_ids) = (ids("oids"), ids("hids"));
            let mut distances = Vec::new();
            for row in f["dists"].as_array().unwrap() {
                for d in row.as_array().unwrap() {
                    distances.push(d.as_f64());
                }
            }
            assert_eq!(distances.len(), gt_ids.len() * pred_ids.len());
            DistanceFrame { frame: f["frameid"].as_i64().unwrap(), gt_ids, pred_ids, distances }
        })
        .collect()
}

fn te_sequence(case: &Value) -> SimilaritySequence {
    let n = case["num_timesteps"].as_u64().unwrap() as usize;
    let ids = |v: &Value| v.as_array().unwrap().iter().map(|x| x.as_u64().unwrap() as usize).collect::<Vec<_>>();
    let frames = (0..n)
        .map(|t| {
            let gt_ids = ids(&case["gt_ids"][t]);
            let pred_ids = ids(&case["tracker_ids"][t]);
            let mut similarity = Vec::new();
            for row in case["similarity_scores"][t].as_array().unwrap() {
                for s in row.as_array().unwrap() {
                    similarity.push(s.as_f64().unwrap());
                }
            }
            assert_eq!(similarity.len(), gt_ids.len() * pred_ids.len());
            SimilarityFrame { gt_ids, pred_ids, similarity }
        })
        .collect();
    SimilaritySequence {
        num_gt_ids: case["num_gt_ids"].as_u64().unwrap() as usize,
        num_pred_ids: case["num_tracker_ids"].as_u64().unwrap() as usize,
        frames,
    }
}

fn kind_name(k: MotEventKind) -> &'static str {
    match k {
        MotEventKind::Match => "MATCH",
        MotEventKind::Switch => "SWITCH",
        MotEventKind::Miss => "MISS",
        MotEventKind::FalsePositive => "FP",
        MotEventKind::Transfer => "TRANSFER",
        MotEventKind::Ascend => "ASCEND",
        MotEventKind::Migrate => "MIGRATE",
    }
}

#[test]
fn motmetrics_toy_cases_reproduce_every_metric_and_event() {
    let expected = load(&mot_ref().join("expected/motmetrics_toy_cases.json"));
    let mut bad = Vec::new();
    let mut compared = 0;
    for (name, exp) in expected.as_object().unwrap() {
        let case = load(&mot_ref().join(format!("toy_cases/{name}.json")));
        let mut acc = MotAccumulator::new();
        for f in mot_frames(&case) {
            acc.update(&f);
        }
        let metrics = acc.metrics();
        let fields = exp["motmetrics_1.4.0"].as_object().unwrap();
        compared += fields.len();
        bad.extend(compare(name, fields, |k| metrics.get(k)));
        // The event stream, without motmetrics' RAW bookkeeping events.
        let want: Vec<&Value> =
            exp["events[FrameId,Type,OId,HId,D]"].as_array().unwrap().iter().filter(|e| e[1] != "RAW").collect();
        let got = acc.events();
        if want.len() != got.len() {
            bad.push(format!("{name}: {} events, expected {}", got.len(), want.len()));
            continue;
        }
        for (w, g) in want.iter().zip(got) {
            let same = w[0].as_i64() == Some(g.frame)
                && w[1].as_str() == Some(kind_name(g.kind))
                && w[2].as_f64().map(|v| v as u64) == g.gt_id
                && w[3].as_f64().map(|v| v as u64) == g.pred_id
                && close(g.distance.unwrap_or(f64::NAN), w[4].as_f64().unwrap_or(f64::NAN));
            if !same {
                bad.push(format!("{name}: event {g:?}, expected {w}"));
            }
        }
        // The assertions of motmetrics' own test.
        let asserts = case["test_asserts"].as_object().unwrap();
        bad.extend(compare(&format!("{name} (test asserts)"), asserts, |k| metrics.get(k)));
    }
    assert!(compared >= 6 * 26, "only {compared} values compared");
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// Our value for a TrackEval summary key; `None` for metrics this project does not implement (VACE).
fn trackeval_value(seq: &SimilaritySequence, key: &str) -> Option<Option<f64>> {
    if key.starts_with("VACE.") {
        return None;
    }
    let h = serde_json::to_value(hota(seq)).unwrap();
    let c = serde_json::to_value(trackeval_clear(seq)).unwrap();
    let i = serde_json::to_value(trackeval_identity(seq)).unwrap();
    let v = if let Some(name) = key.strip_suffix("(mean over alphas)") {
        h.get(name).map(actual_number)
    } else if key == "HOTA(0)" {
        Some(actual_number(&h["per_alpha"]["HOTA"][0]))
    } else if key == "LocA(0)" {
        Some(actual_number(&h["per_alpha"]["LocA"][0]))
    } else if key == "HOTALocA(0)" {
        Some(actual_number(&h["per_alpha"]["HOTA"][0]) * actual_number(&h["per_alpha"]["LocA"][0]))
    } else if let Some(name) = key.strip_prefix("CLEAR.") {
        c.get(name).map(actual_number)
    } else if let Some(name) = key.strip_prefix("Identity.") {
        i.get(name.to_lowercase()).map(actual_number)
    } else if let Some(name) = key.strip_prefix("HOTA.") {
        h.get(name).map(actual_number)
    } else {
        None
    };
    Some(v)
}

#[test]
fn trackeval_toy_cases_reproduce_hota_clear_and_identity() {
    let expected = load(&mot_ref().join("expected/trackeval_toy_cases.json"));
    let mut bad = Vec::new();
    let mut compared = 0;
    for (name, exp) in expected.as_object().unwrap() {
        let case = load(&mot_ref().join(format!("toy_cases/{name}.json")));
        let seq = te_sequence(&case);
        for (key, e) in exp["summary"].as_object().unwrap() {
            match trackeval_value(&seq, key) {
                None => {}
                Some(Some(a)) if close(a, expected_number(e)) => compared += 1,
                Some(a) => bad.push(format!("{name} {key}: got {a:?}, expected {e}")),
            }
        }
        // Every per-α array of HOTA.
        let per_alpha = serde_json::to_value(hota(&seq).per_alpha).unwrap();
        for (key, arr) in exp["raw_trackeval"]["HOTA"].as_object().unwrap() {
            let Some(want) = arr.as_array() else { continue };
            for (a, w) in want.iter().enumerate() {
                let got = actual_number(&per_alpha[key][a]);
                if !close(got, expected_number(w)) {
                    bad.push(format!("{name} HOTA {key}[{a}]: got {got}, expected {w}"));
                }
                compared += 1;
            }
        }
    }
    assert!(compared >= 3 * (40 + 12 * 19), "only {compared} values compared");
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

fn extra() -> Value {
    load(&repo().join("tests/data/mot/expected_extra.json"))
}

/// Compares a report with motmetrics' and TrackEval's numbers for the same files.
fn compare_report(case: &str, report: &aviary::eval::EvalReport, exp: &Value) -> Vec<String> {
    let r = serde_json::to_value(report).unwrap();
    let mut bad = compare(case, exp["motmetrics_1.4.0"].as_object().unwrap(), |k| report.motmetrics.get(k));
    bad.extend(compare(case, exp["trackeval_1.3.0"].as_object().unwrap(), |k| {
        let (group, name) = k.split_once('.')?;
        match group {
            "HOTA" => r["hota"].get(name).map(actual_number),
            "CLEAR" => r["trackeval_clear"].get(name).map(actual_number),
            "Identity" => r["identity"].get(name.to_lowercase()).map(actual_number),
            _ => None,
        }
    }));
    bad
}

#[test]
fn tud_campus_matches_motmetrics_and_trackeval() {
    let dir = mot_ref().join("data/TUD-Campus");
    let gt = read_mot_boxes(&dir.join("gt.txt"), true).unwrap();
    let pred = read_mot_boxes(&dir.join("test.txt"), false).unwrap();
    assert_eq!((gt.len(), pred.len()), (359, 222));
    let report = evaluate_boxes(&gt, &pred, 25.0);
    let bad = compare_report("TUD-Campus", &report, &extra()["tud_campus"]);
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    // The conventions really differ here: motmetrics' MOTP is 1 − IoU, TrackEval's the IoU.
    assert!((report.motmetrics.motp + report.trackeval_clear.MOTP - 1.0).abs() < 1e-12);
}

#[test]
fn synthetic_3d_points_match_motmetrics_and_trackeval_with_the_documented_similarity() {
    let dir = repo().join("tests/data/mot");
    let gt = read_point_table(&dir.join("points_gt.csv"), "bird_id").unwrap();
    let pred = read_point_table(&dir.join("points_pred.csv"), "track_id").unwrap();
    let exp = &extra()["synthetic_points"];
    let report = evaluate_points(&gt, &pred, exp["threshold_m"].as_f64().unwrap(), 30.0);
    let bad = compare_report("points", &report, exp);
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    // Where MT ≥ 0.8 and MT > 0.8 disagree, both are reported.
    assert_eq!((report.motmetrics.mostly_tracked, report.trackeval_clear.MT), (4, 3));
}

#[test]
fn paper_table_counts_continuous_runs_switches_and_reprojection() {
    // Bird 1 is tracked by track 7 for 40 frames, then by track 8 (one switch) for 20 frames;
    // bird 2 by track 9 for 60 frames with one missed frame in the middle.
    let mut gt = String::from("frame,bird_id,x,y,z\n");
    let mut pred = String::from("frame,track_id,x,y,z,vx,vy,vz,n_views,reproj_px\n");
    for f in 0..60 {
        gt.push_str(&format!("{f},1,1.0,1.0,1.0\n{f},2,2.0,2.0,2.0\n"));
        let t1 = if f < 40 { 7 } else { 8 };
        pred.push_str(&format!("{f},{t1},1.01,1.0,1.0,0,0,0,3,{}\n", 10 + f % 20));
        if f != 30 {
            pred.push_str(&format!("{f},9,2.0,2.02,2.0,0,0,0,2,30\n"));
        }
    }
    let dir = tempdir();
    std::fs::write(dir.path().join("gt.csv"), gt).unwrap();
    std::fs::write(dir.path().join("pred.csv"), pred).unwrap();
    let gt = read_point_table(&dir.path().join("gt.csv"), "bird_id").unwrap();
    let pred = read_point_table(&dir.path().join("pred.csv"), "track_id").unwrap();
    let r = evaluate_points(&gt, &pred, 0.1, 1.0); // 1 fps: one frame is one second
    let p = &r.paper;
    assert_eq!(p.id_switches, 1);
    assert!((p.id_switches_per_minute - 1.0).abs() < 1e-12, "{}", p.id_switches_per_minute);
    // Strictly, bird 2's run breaks at the missed frame; a one-frame gap (< 1 s) does not break
    // its identity, so its run is the whole minute.
    let runs: Vec<(u64, f64, f64)> =
        p.birds.iter().map(|b| (b.bird_id, b.longest_strict_run_secs, b.longest_run_secs)).collect();
    assert_eq!(runs, vec![(1, 40.0, 40.0), (2, 30.0, 60.0)]);
    assert_eq!(p.birds[1].track_id, Some(9));
    assert_eq!((p.pct_tracked_over_10s, p.pct_tracked_over_30s, p.pct_tracked_over_60s), (100.0, 100.0, 0.0));
    let s = p.reprojection.as_ref().unwrap();
    assert_eq!(s.count, 119);
    assert_eq!((s.min_px, s.max_px), (Some(10.0), Some(30.0)));
    // 60 rows of 10..29 px (all < 25 except 25..29: 15 of them) and 59 rows of 30 px.
    assert!((s.pct_under_25px.unwrap() - 100.0 * 45.0 / 119.0).abs() < 1e-9);
    assert!((r.rmse_m.unwrap() - ((60.0 * 0.01f64.powi(2) + 59.0 * 0.02f64.powi(2)) / 119.0).sqrt()).abs() < 1e-9);
}

#[test]
fn mot_box_files_with_bad_lines_are_refused_naming_file_and_line() {
    let dir = tempdir();
    let cases = [
        ("short.txt", "1,1,10,10,5,5,1\n2,1,10,10,5\n", "line 2"),
        ("nan.txt", "1,1,10,ten,5,5,1\n", "line 1, column 4"),
        ("dup.txt", "1,1,10,10,5,5,1\n1,1,11,10,5,5,1\n", "line 2"),
        ("empty.txt", "\n\n", "empty"),
    ];
    for (name, text, want) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let err = read_mot_boxes(&path, true).unwrap_err().to_string();
        assert!(err.contains(want) && err.contains(name), "{name}: {err}");
    }
}

#[test]
fn ground_truth_csv_bad_input_names_file_line_and_column() {
    let dir = tempdir();
    let cases = [
        ("missing.csv", "frame,bird_id,x,y\n0,1,1,2\n", "missing column 'z'"),
        ("text.csv", "frame,bird_id,x,y,z\n0,1,1,2,3\n1,1,1,abc,3\n", "line 3, column 'y'"),
        ("dup.csv", "frame,bird_id,x,y,z\n0,1,1,2,3\n0,1,1,2,3\n", "first is on line 2"),
        ("unsorted.csv", "frame,bird_id,x,y,z\n5,1,1,2,3\n4,1,1,2,3\n", "frame 4 comes after frame 5"),
        ("empty.csv", "", "empty"),
        ("header_only.csv", "frame,bird_id,x,y,z\n", "no rows"),
        ("inf.csv", "frame,bird_id,x,y,z\n0,1,inf,2,3\n", "not a finite number"),
    ];
    for (name, text, want) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let err = read_point_table(&path, "bird_id").unwrap_err().to_string();
        assert!(err.contains(want) && err.contains(name), "{name}: {err}");
    }
    // The optional state column is read.
    let path = dir.path().join("state.csv");
    std::fs::write(&path, "frame,bird_id,x,y,z,state\n0,3,1,2,3,perched\n").unwrap();
    assert_eq!(read_point_table(&path, "bird_id").unwrap()[0].state.as_deref(), Some("perched"));
}

#[test]
fn eval_command_prints_json_and_exits_1_on_bad_files() {
    let dir = mot_ref().join("data/TUD-Campus");
    let out = Command::new(env!("CARGO_BIN_EXE_aviary"))
        .args(["eval", "--json", "--gt"])
        .arg(dir.join("gt.txt"))
        .arg("--pred")
        .arg(dir.join("test.txt"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0), "{}", String::from_utf8_lossy(&out.stderr));
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["kind"], "boxes");
    let want = extra()["tud_campus"]["trackeval_1.3.0"]["HOTA.HOTA"].as_f64().unwrap();
    assert!((v["hota"]["HOTA"].as_f64().unwrap() - want).abs() < TOL);

    let tmp = tempdir();
    let bad = tmp.path().join("gt.csv");
    std::fs::write(&bad, "frame,bird_id,x,y,z\n0,1,1,2,3\n0,1,1,2,3\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_aviary"))
        .args(["eval", "--kind", "points", "--gt"])
        .arg(&bad)
        .arg("--pred")
        .arg(repo().join("tests/data/mot/points_pred.csv"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("gt.csv") && stderr.contains("line 3"), "{stderr}");
}
