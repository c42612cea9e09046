//! Landmarks: the clicked, named points of the enclosure that give each view its context. The
//! bounded Voronoi diagram of a view's landmarks assigns every pixel to its nearest landmark; the
//! paper's outlier rule keeps a cross-view match only when both ends fall in cells of the same name.

pub mod voronoi;

pub use voronoi::{BoundedVoronoi, Landmark2d, VoronoiCell};
