//! The one integration-test binary (OpenCV links once). Each module tests one area against known
//! truth: OpenCV reference numbers, synthetic ground truth, or files in ../shared.

mod common;

mod bad_inputs;
mod batch;
mod bench;
mod calibration;
mod cli;
mod corrections;
mod detect;
mod eval;
mod formats;
mod geometry;
#[cfg(feature = "gui")]
mod gui;
#[cfg(feature = "gui")]
mod gui_annotate;
#[cfg(feature = "gui")]
mod gui_matches;
#[cfg(feature = "gui")]
mod gui_projects;
#[cfg(feature = "gui")]
mod gui_report;
#[cfg(feature = "gui")]
mod gui_runs;
mod landmarks;
mod matching;
mod project;
mod reliability;
mod run;
mod synth;
mod track;
mod video;
