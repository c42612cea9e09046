//! Cross-view matching of one frame (the paper's steps 4–6, for every camera pair): k-NN + ratio
//! test (optional cross-check), outlier rejection by the landmark-Voronoi rule and, beyond the
//! paper, by epipolar geometry; voting of surviving matches into one-to-one box correspondences
//! per pair (an assignment, not first-come); and joining the pairs into multi-view bird
//! observations consistent across all cameras. A SIFT-free fast path associates box centres.

pub mod assign;
pub mod associate;
pub mod knn;
pub mod pair;
pub mod stats;

pub use associate::{associate, associate_checked, BirdObservation};
pub use pair::{BoxCorrespondence, MatchFate, PairContext, PairMatches, ViewMatch};
pub use stats::{MatchStats, RunMatchStats};
