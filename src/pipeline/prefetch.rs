//! Read-ahead decoding: one dedicated thread per camera decodes its frames in order into a bounded
//! queue, so decoding of the next frames overlaps the processing of the current one and the
//! cameras decode in parallel without taking rayon's workers. Memory stays bounded by the queue
//! depth (frames × cameras decoded images).

use crate::video::{read_for_pipeline, FrameSource, PipelineDecoding};
use crate::{Error, Result};
use crossbeam_channel::{bounded, Receiver, Sender};
use opencv::core::Mat;
use std::ops::Range;
use std::thread::JoinHandle;

/// Frames decoded ahead per camera by `aviary run` and the benchmark (each 1080p frame is 2 MB
/// grey, 6 MB BGR; with 4 BGR frames the demo's peak RSS rose from 359 to 528 MiB over inline
/// decoding).
pub const DEFAULT_DEPTH: usize = 2;

/// A camera frame that could not be decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct DamagedFrame {
    pub camera_index: usize,
    /// Project frame index.
    pub frame: usize,
    /// The decoder's error (names the file and the camera's own frame index).
    pub message: String,
}

/// Frames of a fixed range, decoded ahead on one thread per camera.
pub struct PrefetchReader {
    receivers: Vec<Receiver<Result<Option<Mat>>>>,
    /// Decoded frames handed back for their buffers to be decoded into again.
    recycle: Vec<Sender<Mat>>,
    threads: Vec<JoinHandle<()>>,
    next_frame: usize,
    end_frame: usize,
}

impl PrefetchReader {
    /// Starts decoding `range` (project frames) of every source; `offsets[c]` maps a project frame
    /// to camera c's own frame index. `depth` (≥ 1) frames per camera are decoded ahead, as
    /// `decoding` says (grey or BGR).
    pub fn start(
        sources: Vec<Box<dyn FrameSource>>,
        offsets: Vec<i64>,
        range: Range<usize>,
        depth: usize,
        decoding: PipelineDecoding,
    ) -> Self {
        let mut receivers = Vec::with_capacity(sources.len());
        let mut recycle = Vec::with_capacity(sources.len());
        let mut threads = Vec::with_capacity(sources.len());
        for (c, (mut source, offset)) in sources.into_iter().zip(offsets).enumerate() {
            let (tx, rx) = bounded(depth.max(1));
            // Room for every frame that can be out at once: queued, in the caller's hands, returned.
            let (back_tx, back_rx) = bounded::<Mat>(depth.max(1) + 2);
            recycle.push(back_tx);
            let frames = range.clone();
            let spawned = std::thread::Builder::new().name(format!("decode-{c}")).spawn(move || {
                for frame in frames {
                    let own = frame as i64 + offset;
                    let item = if own < 0 {
                        Ok(None)
                    } else {
                        let mut image = back_rx.try_recv().unwrap_or_default();
                        read_for_pipeline(source.as_mut(), own as usize, decoding, &mut image).map(|()| Some(image))
                    };
                    // A frame that fails to decode is reported and decoding goes on with the next
                    // one ([`PrefetchReader::read_lenient`] runs around it). The receiver is gone
                    // when the run stopped early: stop decoding.
                    if tx.send(item).is_err() {
                        return;
                    }
                }
            });
            match spawned {
                Ok(handle) => threads.push(handle),
                Err(e) => {
                    // No thread: hand the failure to the first read of this camera.
                    let (tx, rx_err) = bounded(1);
                    let _ = tx.send(Err(Error::Usage(format!("cannot start a decoding thread: {e}"))));
                    receivers.push(rx_err);
                    continue;
                }
            }
            receivers.push(rx);
        }
        Self { receivers, recycle, threads, next_frame: range.start, end_frame: range.end }
    }

    /// The decoded frames of every camera for project frame `frame`, which must be the next frame
    /// of the range.
    pub fn read(&mut self, frame: usize) -> Result<Vec<Option<Mat>>> {
        if frame != self.next_frame || frame >= self.end_frame {
            return Err(Error::Usage(format!(
                "read-ahead decoder: asked for frame {frame}, next is {} (range ends at {})",
                self.next_frame, self.end_frame
            )));
        }
        let images = self
            .receivers
            .iter()
            .map(|rx| {
                rx.recv()
                    .unwrap_or_else(|_| Err(Error::Usage(format!("the decoding thread stopped before frame {frame}"))))
            })
            .collect::<Result<Vec<_>>>()?;
        self.next_frame += 1;
        Ok(images)
    }

    /// As [`Self::read`], but a camera frame that cannot be decoded (a damaged or truncated video)
    /// is `None` and listed in the returned [`DamagedFrame`]s instead of ending the read; other
    /// failures still do.
    pub fn read_lenient(&mut self, frame: usize) -> Result<(Vec<Option<Mat>>, Vec<DamagedFrame>)> {
        if frame != self.next_frame || frame >= self.end_frame {
            return Err(Error::Usage(format!(
                "read-ahead decoder: asked for frame {frame}, next is {} (range ends at {})",
                self.next_frame, self.end_frame
            )));
        }
        let mut images = Vec::with_capacity(self.receivers.len());
        let mut damaged = Vec::new();
        for (camera_index, rx) in self.receivers.iter().enumerate() {
            match rx.recv() {
                Ok(Ok(image)) => images.push(image),
                Ok(Err(e @ Error::Video { .. })) => {
                    images.push(None);
                    damaged.push(DamagedFrame { camera_index, frame, message: e.to_string() });
                }
                Ok(Err(e)) => return Err(e),
                Err(_) => return Err(Error::Usage(format!("the decoding thread stopped before frame {frame}"))),
            }
        }
        self.next_frame += 1;
        Ok((images, damaged))
    }

    /// Hands frames from [`Self::read`] back so that their buffers are decoded into again instead
    /// of allocating (and page-faulting) a new 6 MB image per 1080p frame. Optional.
    pub fn recycle(&self, images: Vec<Option<Mat>>) {
        for (tx, image) in self.recycle.iter().zip(images) {
            if let Some(image) = image {
                // A full return queue just drops the frame.
                let _ = tx.try_send(image);
            }
        }
    }
}

impl Drop for PrefetchReader {
    fn drop(&mut self) {
        // Dropping the receivers makes blocked senders fail, so every thread ends.
        self.receivers.clear();
        self.recycle.clear();
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
