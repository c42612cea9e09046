//! Joins pairwise box correspondences into multi-view bird observations that are consistent
//! across all cameras: a bird seen in A, B and C is one observation, and no observation holds two
//! boxes of one camera. Edges are taken strongest first (Kruskal-like); an edge that would put two
//! boxes of the same camera into one observation is dropped.

use super::pair::PairMatches;
use serde::Serialize;
use std::collections::BTreeMap;

/// Accepts or refuses a set of `(camera_index, box_index)` views as one bird.
pub type ViewCheck<'a> = &'a dyn Fn(&[(usize, usize)]) -> bool;

/// One bird as seen by several cameras: `(camera_index, box_index)` pairs, sorted by camera.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct BirdObservation {
    pub views: Vec<(usize, usize)>,
}

struct Components {
    parent: Vec<usize>,
    /// For each root: camera → box present.
    members: Vec<BTreeMap<usize, usize>>,
}

impl Components {
    fn find(&mut self, x: usize) -> usize {
        let mut r = x;
        while self.parent[r] != r {
            r = self.parent[r];
        }
        let mut y = x;
        while self.parent[y] != r {
            let next = self.parent[y];
            self.parent[y] = r;
            y = next;
        }
        r
    }
}

/// Associates the pairs of one frame. `boxes_per_camera[c]` is the number of boxes of camera c.
/// Returns observations with ≥ 2 views; boxes left alone are single-view observations (listed
/// separately by the caller as 2D evidence).
pub fn associate(pairs: &[PairMatches], boxes_per_camera: &[usize]) -> Vec<BirdObservation> {
    associate_checked(pairs, boxes_per_camera, &|_| true)
}

/// As [`associate`], and an edge is taken only when `consistent` accepts the merged set of views
/// (for example: their box centres triangulate to one point within a residual).
pub fn associate_checked(
    pairs: &[PairMatches],
    boxes_per_camera: &[usize],
    consistent: ViewCheck<'_>,
) -> Vec<BirdObservation> {
    let mut offsets = Vec::with_capacity(boxes_per_camera.len());
    let mut total = 0;
    for n in boxes_per_camera {
        offsets.push(total);
        total += n;
    }
    let node = |cam: usize, b: usize| offsets[cam] + b;
    let mut owner = vec![(0usize, 0usize); total];
    for (cam, n) in boxes_per_camera.iter().enumerate() {
        for b in 0..*n {
            owner[node(cam, b)] = (cam, b);
        }
    }
    let mut comps = Components {
        parent: (0..total).collect(),
        members: (0..total).map(|i| BTreeMap::from([(owner[i].0, owner[i].1)])).collect(),
    };
    let mut edges: Vec<(usize, usize, usize)> = Vec::new();
    for p in pairs {
        for c in &p.correspondences {
            if p.camera_a < boxes_per_camera.len()
                && p.camera_b < boxes_per_camera.len()
                && c.box_a < boxes_per_camera[p.camera_a]
                && c.box_b < boxes_per_camera[p.camera_b]
            {
                edges.push((c.votes, node(p.camera_a, c.box_a), node(p.camera_b, c.box_b)));
            }
        }
    }
    // Strongest first; ties broken by node ids so the result is deterministic.
    edges.sort_by(|x, y| y.0.cmp(&x.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    for (_, u, v) in edges {
        let (ru, rv) = (comps.find(u), comps.find(v));
        if ru == rv {
            continue;
        }
        let clash = comps.members[ru].keys().any(|cam| comps.members[rv].contains_key(cam));
        if clash {
            continue;
        }
        let merged: Vec<(usize, usize)> =
            comps.members[ru].iter().chain(comps.members[rv].iter()).map(|(c, b)| (*c, *b)).collect();
        if !consistent(&merged) {
            continue;
        }
        let moved = std::mem::take(&mut comps.members[rv]);
        comps.members[ru].extend(moved);
        comps.parent[rv] = ru;
    }
    let mut out: Vec<BirdObservation> = (0..total)
        .filter(|&i| comps.parent[i] == i && comps.members[i].len() >= 2)
        .map(|i| BirdObservation { views: comps.members[i].iter().map(|(c, b)| (*c, *b)).collect() })
        .collect();
    out.sort_by(|a, b| a.views.cmp(&b.views));
    out
}
