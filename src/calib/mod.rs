//! Calibration: chessboard intrinsics, PnP extrinsics from clicked known points, multi-camera
//! bundle adjustment, and the interchange formats (calibration JSON, Anipose TOML, OpenCV YAML).

pub mod bundle;
pub mod extrinsics;
pub mod formats;
pub mod intrinsics;

pub use formats::CalibrationSet;
