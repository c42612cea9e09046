//! Video files decoded by the system FFmpeg directly (the C shim `native/ffvideo.c`), for random
//! access: a seek goes to the keyframe at or before the frame and, on the way, the decoder drops
//! the frames nothing refers to. OpenCV's `VideoCapture` seeks to the keyframe before *frame − 16*
//! and decodes every frame from there, which made a seek in a 1080p GoPro-style clip cost two to
//! three times as much. Frames are numbered and converted as OpenCV does (n-th decoded frame from
//! the start; bicubic swscale to packed BGR), so both give the same pixels — a test checks it.
//!
//! While scrubbing (a seek right after a seek) the decoder is also drained right after the
//! asked-for frame's packet instead of being fed the packets its B-frame reordering would wait for
//! (everything the frame refers to precedes it in decoding order): the frame comes sooner, and a
//! following sequential read seeks once more. A single jump is not drained, so playing or
//! stepping on from it stays sequential.
//!
//! Used where seek latency matters (the app's frame worker, `aviary bench --seeks`) and, reading
//! grey, by the batch pipeline ([`super::PipelineDecoding::Grey`]): the luma plane expanded to
//! full range, without the chroma upsampling and BGR conversion it does not need.

use super::{FrameSource, SourceInfo};
use crate::{Error, Result};
use opencv::core::{Mat, MatTraitConst, MatTraitManual, CV_8UC1, CV_8UC3};
use std::ffi::{c_char, c_int, CStr, CString};
use std::path::Path;

#[repr(C)]
struct AvfVideo {
    _private: [u8; 0],
}

#[repr(C)]
#[derive(Default)]
struct AvfInfo {
    frame_count: i64,
    fps: f64,
    width: i32,
    height: i32,
}

extern "C" {
    fn avf_open(path: *const c_char, threads: c_int, err: *mut c_char, err_len: usize) -> *mut AvfVideo;
    fn avf_close(v: *mut AvfVideo);
    fn avf_info(v: *const AvfVideo, out: *mut AvfInfo);
    fn avf_error(v: *const AvfVideo) -> *const c_char;
    fn avf_read(v: *mut AvfVideo, index: i64, out: *mut u8, stride: i64, fast_seek: c_int) -> c_int;
    fn avf_read_grey(v: *mut AvfVideo, index: i64, out: *mut u8, stride: i64, fast_seek: c_int) -> c_int;
    fn avf_last_read_cost(v: *const AvfVideo, decoded: *mut i64, seeks: *mut i64);
}

/// What the last read cost the decoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ReadCost {
    /// Frames the decoder returned (the asked-for one included).
    pub decoded_frames: u64,
    /// Seeks in the container.
    pub seeks: u64,
}

/// A video file with fast frame-accurate random access (see the module docs).
pub struct FfmpegVideo {
    info: SourceInfo,
    handle: *mut AvfVideo,
}

// The handle is owned by this value alone and only used through `&mut self`.
unsafe impl Send for FfmpegVideo {}

impl FfmpegVideo {
    /// Opens `path`, decoding with `threads` threads (0: as many as the machine has).
    pub fn open(path: &Path, threads: usize) -> Result<Self> {
        if !path.exists() {
            return Err(Error::video(path, "file not found"));
        }
        std::fs::File::open(path).map_err(|source| Error::Read { path: path.to_path_buf(), source })?;
        let c_path = CString::new(path.to_string_lossy().as_bytes())
            .map_err(|_| Error::video(path, "the path holds a NUL byte"))?;
        let mut err = vec![0 as c_char; 512];
        // SAFETY: c_path is NUL-terminated; err is a writable buffer of the length given.
        let handle = unsafe { avf_open(c_path.as_ptr(), threads.min(64) as c_int, err.as_mut_ptr(), err.len()) };
        if handle.is_null() {
            // SAFETY: the shim writes a NUL-terminated message into err.
            let message = unsafe { CStr::from_ptr(err.as_ptr()) }.to_string_lossy().into_owned();
            return Err(Error::video(path, message));
        }
        let mut raw = AvfInfo::default();
        // SAFETY: handle is a live handle from avf_open.
        unsafe { avf_info(handle, &mut raw) };
        let info = SourceInfo {
            path: path.to_path_buf(),
            frame_count: raw.frame_count.max(0) as usize,
            fps: raw.fps,
            width: raw.width.max(0) as u32,
            height: raw.height.max(0) as u32,
            frame_folder: false,
        };
        Ok(Self { info, handle })
    }

    /// What the last read cost (frames decoded, seeks).
    pub fn last_read_cost(&self) -> ReadCost {
        let (mut decoded, mut seeks) = (0i64, 0i64);
        // SAFETY: handle is live for as long as self.
        unsafe { avf_last_read_cost(self.handle, &mut decoded, &mut seeks) };
        ReadCost { decoded_frames: decoded.max(0) as u64, seeks: seeks.max(0) as u64 }
    }

    fn last_error(&self) -> String {
        // SAFETY: avf_error returns a NUL-terminated string owned by the handle.
        unsafe { CStr::from_ptr(avf_error(self.handle)) }.to_string_lossy().into_owned()
    }
}

impl Drop for FfmpegVideo {
    fn drop(&mut self) {
        // SAFETY: handle came from avf_open and is closed once.
        unsafe { avf_close(self.handle) };
    }
}

impl FrameSource for FfmpegVideo {
    fn info(&self) -> &SourceInfo {
        &self.info
    }

    fn read_into(&mut self, index: usize, frame: &mut Mat) -> Result<()> {
        self.read_as(index, frame, false)
    }

    fn read_grey_into(&mut self, index: usize, frame: &mut Mat) -> Result<()> {
        self.read_as(index, frame, true)
    }

    fn decodes_grey(&self) -> bool {
        true
    }
}

impl FfmpegVideo {
    /// Frame `index` into `frame`: packed BGR, or grey (the luma plane in full range).
    fn read_as(&mut self, index: usize, frame: &mut Mat, grey: bool) -> Result<()> {
        super::check_index(&self.info, index)?;
        let (rows, cols) = (self.info.height as i32, self.info.width as i32);
        let (typ, channels) = if grey { (CV_8UC1, 1) } else { (CV_8UC3, 3) };
        let fits = frame.rows() == rows && frame.cols() == cols && frame.typ() == typ && frame.is_continuous();
        if !fits {
            // SAFETY: every byte of the new matrix is written by the conversion below.
            *frame = unsafe { Mat::new_rows_cols(rows, cols, typ) }?;
        }
        // Continuous: rows follow each other without padding.
        let stride = cols as i64 * channels;
        let bytes = frame.data_bytes_mut()?;
        if (bytes.len() as i64) < stride * rows as i64 {
            return Err(Error::video(&self.info.path, "the frame buffer is too small"));
        }
        // SAFETY: bytes holds `rows` rows of `stride` bytes, at least width × channels each.
        let code = unsafe {
            if grey {
                avf_read_grey(self.handle, index as i64, bytes.as_mut_ptr(), stride, 1)
            } else {
                avf_read(self.handle, index as i64, bytes.as_mut_ptr(), stride, 1)
            }
        };
        if code < 0 {
            return Err(Error::video(&self.info.path, format!("cannot decode frame {index}: {}", self.last_error())));
        }
        Ok(())
    }
}
