//! The app's views. Each receives the narrowest context it needs (borrowed slices of the
//! document, its own widget state) and returns the actions the user took; the app turns actions
//! into undoable edits or worker jobs.

pub mod annotate;
pub mod calibration;
pub mod camera;
pub mod landmarks;
pub mod matches;
pub mod params;
pub mod project;
pub mod report;
pub mod review;
pub mod runs;
pub mod scrubber;
pub mod tracks3d;
