//! # aviary — the engine
//!
//! Turns several synchronized aviary videos into identity-consistent 3D trajectories of visually
//! similar small birds (after Moradi et al., WACV 2025). This crate is the engine: it never imports
//! egui. The desktop app (`gui` feature, `src/gui`) and the command line (`src/cli`) both drive it.
//!
//! Data flows one way: frames → detections → masks/keypoints → matches → correspondences →
//! 3D points → tracks.
//!
//! # Conventions
//! - World frame: origin at a floor corner of the enclosure, metres, z up.
//! - Camera frame: OpenCV optical frame (x right, y down, z forward), metres.
//! - Poses are world-to-camera, as OpenCV's `rvec`/`tvec`: `point_in_camera = R · point_in_world + t`.
//!   Transforms read right to left: `camera_from_world`.
//! - Image coordinates are pixels with the origin at the centre of the top-left pixel (OpenCV).
//! - Geometry is `f64`; angles are radians; units are in names (`_px`, `_m`, `_secs`).
//! - Frame indices are zero-based; a camera's `frame_offset` maps the project's (synchronized) frame
//!   index to the camera's own: `camera_frame = project_frame + frame_offset`.

pub mod batch;
pub mod bench;
pub mod calib;
pub mod cli;
pub mod config;
pub mod detect;
pub mod error;
pub mod eval;
pub mod features;
pub mod geometry;
pub mod io;
pub mod landmarks;
pub mod matching;
pub mod pipeline;
pub mod project;
pub mod synth;
pub mod track;
pub mod video;

#[cfg(feature = "gui")]
pub mod gui;

pub use error::{Error, Result};
