//! Camera model, projection and N-view triangulation. Pure nalgebra: no OpenCV calls, so these run
//! anywhere; tests compare them with OpenCV's `projectPoints`/`undistortPoints`.

pub mod camera;
pub mod lsq;
pub mod triangulation;

pub use camera::{Camera, LensModel};
pub use triangulation::{triangulate, triangulate_consensus, Triangulated, ViewObservation};
