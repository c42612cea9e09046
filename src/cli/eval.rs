//! `aviary eval`: tracking metrics of predictions against ground truth — MOTChallenge boxes or 3D
//! points (our `trajectories.csv` against a `frame,bird_id,x,y,z[,state]` CSV).

use crate::eval::input::looks_like_boxes;
use crate::eval::{evaluate_boxes, evaluate_points, read_mot_boxes, EvalKind, EvalReport};
use crate::io::read_text;
use crate::track::output::read_point_table;
use crate::Error;
use std::path::PathBuf;

/// Arguments of `aviary eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Ground truth: MOTChallenge text (boxes) or a CSV frame,bird_id,x,y,z[,state] (points).
    #[arg(long)]
    pub gt: PathBuf,
    /// Predictions: MOTChallenge text (boxes) or trajectories.csv (points).
    #[arg(long, alias = "tracks")]
    pub pred: PathBuf,
    /// What the files hold (default: detected from the ground truth file).
    #[arg(long, value_enum)]
    pub kind: Option<KindArg>,
    /// Points: largest 3D distance of a match, metres (HOTA similarity is max(0, 1 − d/(2·threshold))).
    #[arg(long, alias = "threshold", default_value_t = 0.1)]
    pub threshold_m: f64,
    /// Frame rate, for ID switches per minute and tracked durations.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Print the full report as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum KindArg {
    Boxes,
    Points,
}

/// Reads both files and computes the report.
pub fn evaluate(args: &EvalArgs) -> anyhow::Result<EvalReport> {
    if !(args.fps.is_finite() && args.fps > 0.0) {
        return Err(Error::Usage(format!("--fps must be a positive number, not {}", args.fps)).into());
    }
    if !(args.threshold_m.is_finite() && args.threshold_m > 0.0) {
        return Err(Error::Usage(format!("--threshold-m must be a positive number, not {}", args.threshold_m)).into());
    }
    let kind = match args.kind {
        Some(KindArg::Boxes) => EvalKind::Boxes,
        Some(KindArg::Points) => EvalKind::Points,
        None => {
            if looks_like_boxes(&read_text(&args.gt)?) {
                EvalKind::Boxes
            } else {
                EvalKind::Points
            }
        }
    };
    Ok(match kind {
        EvalKind::Boxes => {
            let gt = read_mot_boxes(&args.gt, true)?;
            let pred = read_mot_boxes(&args.pred, false)?;
            evaluate_boxes(&gt, &pred, args.fps)
        }
        EvalKind::Points => {
            let gt = read_point_table(&args.gt, "bird_id")?;
            let pred = read_point_table(&args.pred, "track_id")?;
            evaluate_points(&gt, &pred, args.threshold_m, args.fps)
        }
    })
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}")).unwrap_or_else(|| "-".into())
}

pub fn run(args: EvalArgs) -> anyhow::Result<()> {
    let r = evaluate(&args)?;
    if args.json {
        return super::print_json(&r);
    }
    let m = &r.motmetrics;
    let unit = match r.kind {
        EvalKind::Boxes => "1 − IoU".to_string(),
        EvalKind::Points => "m".to_string(),
    };
    println!(
        "{} frames, {} ground-truth ids ({} evaluated at {})",
        m.num_frames,
        m.num_unique_objects,
        match r.kind {
            EvalKind::Boxes => "boxes".to_string(),
            EvalKind::Points => "points".to_string(),
        },
        match r.kind {
            EvalKind::Boxes => "IoU ≥ 0.5".to_string(),
            EvalKind::Points => format!("d ≤ {} m", r.threshold),
        }
    );
    println!("CLEAR-MOT (motmetrics convention: MOTP is a distance, MT ≥ 80 %)");
    println!(
        "  MOTA {:.4}  MOTP {:.4} {unit}  FP {}  FN {}  IDSW {}  Frag {}",
        m.mota, m.motp, m.num_false_positives, m.num_misses, m.num_switches, m.num_fragmentations
    );
    println!(
        "  MT {}  PT {}  ML {}  precision {:.4}  recall {:.4}",
        m.mostly_tracked, m.partially_tracked, m.mostly_lost, m.precision, m.recall
    );
    let t = &r.trackeval_clear;
    println!("CLEAR-MOT (TrackEval convention: MOTP is a similarity, MT > 80 %)");
    println!(
        "  MOTA {:.4}  MOTP {:.4}  IDSW {}  Frag {}  MT {}  PT {}  ML {}",
        t.MOTA, t.MOTP, t.IDSW, t.Frag, t.MT, t.PT, t.ML
    );
    let i = &r.identity;
    println!(
        "Identity: IDF1 {:.4}  IDP {:.4}  IDR {:.4}  (IDTP {} IDFP {} IDFN {})",
        i.idf1, i.idp, i.idr, i.idtp, i.idfp, i.idfn
    );
    let h = &r.hota;
    println!(
        "HOTA {:.4}  DetA {:.4}  AssA {:.4}  LocA {:.4}  (means over α = 0.05…0.95)",
        h.HOTA, h.DetA, h.AssA, h.LocA
    );
    if let Some(rmse) = r.rmse_m {
        println!("3D RMSE of matches: {:.4} m", rmse);
    }
    let p = &r.paper;
    println!(
        "Paper table: ID switches {} ({:.2} per minute over {:.2} min)",
        p.id_switches, p.id_switches_per_minute, p.minutes
    );
    println!(
        "  birds tracked continuously > 10 s {:.1} %, > 30 s {:.1} %, > 60 s {:.1} % (of {}; gaps ≤ {} s; > 60 s with no gap {:.1} %)",
        p.pct_tracked_over_10s,
        p.pct_tracked_over_30s,
        p.pct_tracked_over_60s,
        p.gt_birds,
        p.continuity_gap_secs,
        p.pct_tracked_over_60s_strict
    );
    if let Some(s) = &p.reprojection {
        println!(
            "  reprojection error {} ± {} px, min {}, max {}, {} % under 25 px ({} rows)",
            opt(s.mean_px, 2),
            opt(s.std_px, 2),
            opt(s.min_px, 2),
            opt(s.max_px, 2),
            opt(s.pct_under_25px, 1),
            s.count
        );
    }
    Ok(())
}
