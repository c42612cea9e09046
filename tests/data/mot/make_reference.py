"""Reference numbers for tests/eval.rs that ../shared/reference/mot/expected does not hold.

1. TUD-Campus (../shared/reference/mot/data/TUD-Campus): every metric from py-motmetrics 1.4.0 and
   TrackEval 1.3.0 (MOT15 benchmark, so no pre-processing beyond dropping zero-flagged GT).
2. A seeded synthetic 3-D point case (written beside this script as points_gt.csv / points_pred.csv in
   aviary's formats): motmetrics with Euclidean distance gated at THRESHOLD_M, and TrackEval's metrics
   with similarity max(0, 1 - d / (2 * THRESHOLD_M)) — match iff similarity >= 0.5 iff d <= THRESHOLD_M.

Run (any machine with PyPI):
    python3 -m venv /tmp/mm && /tmp/mm/bin/pip install motmetrics==1.4.0 trackeval==1.3.0 "numpy<2" pandas==1.5.3 "scipy<1.14"
    /tmp/mm/bin/python tests/data/mot/make_reference.py
It rewrites tests/data/mot/expected_extra.json (and the two point CSVs).
"""

import json
import os
import shutil
import tempfile

import numpy as np
import pandas as pd
import motmetrics as mm
import trackeval
from trackeval.metrics import HOTA, CLEAR, Identity

HERE = os.path.dirname(os.path.abspath(__file__))
TUD = os.path.join(HERE, "../../../../shared/reference/mot/data/TUD-Campus")
THRESHOLD_M = 0.1

MM_METRICS = [
    "num_frames", "num_matches", "num_switches", "num_transfer", "num_ascend", "num_migrate",
    "num_false_positives", "num_misses", "num_detections", "num_objects", "num_predictions",
    "num_unique_objects", "mostly_tracked", "partially_tracked", "mostly_lost", "num_fragmentations",
    "motp", "mota", "precision", "recall", "idfp", "idfn", "idtp", "idp", "idr", "idf1",
]


def mm_summary(acc):
    mh = mm.metrics.create()
    s = mh.compute(acc, metrics=MM_METRICS, name="x")
    return {k: float(s[k].iloc[0]) for k in MM_METRICS}


def te_summary(data):
    out = {}
    hota = HOTA().eval_sequence(data)
    for k in ["HOTA", "DetA", "AssA", "DetRe", "DetPr", "AssRe", "AssPr", "LocA", "OWTA"]:
        out[f"HOTA.{k}"] = float(np.mean(hota[k]))
    clear = CLEAR().eval_sequence(data)
    for k in ["MOTA", "MOTP", "MODA", "CLR_Re", "CLR_Pr", "MTR", "PTR", "MLR", "sMOTA", "CLR_TP", "CLR_FN",
              "CLR_FP", "IDSW", "MT", "PT", "ML", "Frag"]:
        out[f"CLEAR.{k}"] = float(clear[k])
    ident = Identity().eval_sequence(data)
    for k in ["IDF1", "IDR", "IDP", "IDTP", "IDFN", "IDFP"]:
        out[f"Identity.{k}"] = float(ident[k])
    return out


def tud_motmetrics():
    gt = mm.io.loadtxt(os.path.join(TUD, "gt.txt"), fmt="mot15-2D", min_confidence=1)
    ts = mm.io.loadtxt(os.path.join(TUD, "test.txt"), fmt="mot15-2D")
    acc = mm.utils.compare_to_groundtruth(gt, ts, "iou", distth=0.5)
    return mm_summary(acc)


def tud_trackeval():
    tmp = tempfile.mkdtemp()
    try:
        gt_dir = os.path.join(tmp, "gt", "MOT15-train", "TUD-Campus")
        os.makedirs(os.path.join(gt_dir, "gt"))
        shutil.copy(os.path.join(TUD, "gt.txt"), os.path.join(gt_dir, "gt", "gt.txt"))
        n_frames = int(max(int(l.split(",")[0]) for l in open(os.path.join(TUD, "gt.txt")) if l.strip()))
        with open(os.path.join(gt_dir, "seqinfo.ini"), "w") as f:
            f.write(f"[Sequence]\nname=TUD-Campus\nseqLength={n_frames}\n")
        tr_dir = os.path.join(tmp, "trackers", "MOT15-train", "test", "data")
        os.makedirs(tr_dir)
        shutil.copy(os.path.join(TUD, "test.txt"), os.path.join(tr_dir, "TUD-Campus.txt"))
        ds = trackeval.datasets.MotChallenge2DBox({
            "GT_FOLDER": os.path.join(tmp, "gt"), "TRACKERS_FOLDER": os.path.join(tmp, "trackers"),
            "BENCHMARK": "MOT15", "SPLIT_TO_EVAL": "train", "TRACKERS_TO_EVAL": ["test"],
            "SEQ_INFO": {"TUD-Campus": n_frames}, "PRINT_CONFIG": False,
        })
        raw = ds.get_raw_seq_data("test", "TUD-Campus")
        data = ds.get_preprocessed_seq_data(raw, "pedestrian")
        return te_summary(data)
    finally:
        shutil.rmtree(tmp)


def synthetic_points():
    """Six birds on noisy helices over 60 frames; the 'tracker' drops detections, swaps two ids halfway,
    fragments one track and adds false positives."""
    rng = np.random.default_rng(20250305)
    n_frames, n_birds = 60, 6
    gt_rows, pred_rows = [], []
    for b in range(n_birds):
        phase = rng.uniform(0, 2 * np.pi)
        centre = rng.uniform([0.5, 0.5, 0.5], [2.0, 4.0, 2.0])
        start = int(rng.integers(0, 10))
        stop = int(rng.integers(45, n_frames + 1))
        for f in range(start, stop):
            t = f / 30.0
            p = centre + np.array([0.15 * np.cos(2 * t + phase), 0.15 * np.sin(2 * t + phase), 0.05 * t])
            gt_rows.append((f, b + 1, *p))
            if rng.uniform() < 0.1:
                continue  # missed
            tid = b + 1
            if b in (0, 1) and f >= 30:
                tid = 2 - b  # ids 1 and 2 swap
            if b == 3 and f >= 40:
                tid = 40  # fragment
            noise = rng.normal(0, 0.04, 3)
            pred_rows.append((f, tid, *(p + noise)))
    for f in range(n_frames):
        if rng.uniform() < 0.2:
            pred_rows.append((f, 100 + f, *rng.uniform([0, 0, 0], [2.4, 4.5, 2.4])))
    gt = pd.DataFrame(gt_rows, columns=["frame", "bird_id", "x", "y", "z"]).sort_values(["frame", "bird_id"])
    pred = pd.DataFrame(pred_rows, columns=["frame", "track_id", "x", "y", "z"]).sort_values(["frame", "track_id"])
    gt.to_csv(os.path.join(HERE, "points_gt.csv"), index=False, float_format="%.6f")
    pred_out = pred.copy()
    for c in ["vx", "vy", "vz"]:
        pred_out[c] = 0.0
    pred_out["n_views"] = 3
    pred_out["reproj_px"] = 1.0
    pred_out.to_csv(os.path.join(HERE, "points_pred.csv"), index=False, float_format="%.6f")
    # Re-read what was written so the numbers are those of the files.
    gt = pd.read_csv(os.path.join(HERE, "points_gt.csv"))
    pred = pd.read_csv(os.path.join(HERE, "points_pred.csv"))

    gdf = gt.rename(columns={"frame": "FrameId", "bird_id": "Id", "x": "X", "y": "Y", "z": "Z"})
    pdf = pred.rename(columns={"frame": "FrameId", "track_id": "Id", "x": "X", "y": "Y", "z": "Z"})
    gdf = gdf.set_index(["FrameId", "Id"])
    pdf = pdf.set_index(["FrameId", "Id"])
    acc = mm.utils.compare_to_groundtruth(gdf, pdf, "euc", distfields=["X", "Y", "Z"], distth=THRESHOLD_M)
    mm_res = mm_summary(acc)

    frames = sorted(set(gt.frame) | set(pred.frame))
    gt_map = {v: i for i, v in enumerate(sorted(gt.bird_id.unique()))}
    tr_map = {v: i for i, v in enumerate(sorted(pred.track_id.unique()))}
    data = {"gt_ids": [], "tracker_ids": [], "similarity_scores": [], "num_timesteps": len(frames),
            "num_gt_ids": len(gt_map), "num_tracker_ids": len(tr_map), "num_gt_dets": len(gt),
            "num_tracker_dets": len(pred)}
    for f in frames:
        g = gt[gt.frame == f]
        p = pred[pred.frame == f]
        data["gt_ids"].append(np.array([gt_map[v] for v in g.bird_id], dtype=int))
        data["tracker_ids"].append(np.array([tr_map[v] for v in p.track_id], dtype=int))
        gp = g[["x", "y", "z"]].to_numpy()
        pp = p[["x", "y", "z"]].to_numpy()
        d = np.sqrt(((gp[:, None, :] - pp[None, :, :]) ** 2).sum(-1)) if len(gp) and len(pp) else np.zeros((len(gp), len(pp)))
        data["similarity_scores"].append(np.maximum(0.0, 1.0 - d / (2 * THRESHOLD_M)))
    return mm_res, te_summary(data)


def main():
    mm_pts, te_pts = synthetic_points()
    out = {
        "generator": "tests/data/mot/make_reference.py with motmetrics 1.4.0 and trackeval 1.3.0",
        "tud_campus": {"motmetrics_1.4.0": tud_motmetrics(), "trackeval_1.3.0": tud_trackeval()},
        "synthetic_points": {"threshold_m": THRESHOLD_M, "motmetrics_1.4.0": mm_pts, "trackeval_1.3.0": te_pts},
    }
    with open(os.path.join(HERE, "expected_extra.json"), "w") as f:
        json.dump(out, f, indent=1, sort_keys=True)
        f.write("\n")
    print(json.dumps(out, indent=1, sort_keys=True))


if __name__ == "__main__":
    main()
