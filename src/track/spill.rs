//! The older points of long tracks, kept in an anonymous temporary file while a run goes on, so
//! that a run's memory does not grow with the trajectories it builds.
//!
//! The online tracker needs only the last frames of a track (a hand-over replaces a few frames,
//! a fragment's trailing coasted frames are dropped, gap closing looks at the last points before
//! a later track starts); with `tracking.memory_tail_frames` > 0 a live track whose in-memory
//! points exceed twice that many writes all but the last `memory_tail_frames` of them here as
//! one [`Segment`], and a fragment ending keeps only what gap closing needs in memory. The
//! offline finish reads each trajectory's segments back once, one trajectory at a time.
//!
//! The file is created on the first write, in the folder given ([`PointSpill::in_dir`]: a run
//! puts it beside its run folder, in the project's `runs/`, so that it lands on the disk the
//! results go to and not on a `/tmp` that may live in memory) or else the system's temporary
//! folder; it is unlinked at once (`tempfile::tempfile_in`), so the operating system removes it
//! when the run ends, even after a crash. It holds each point exactly (little-endian `f64`s:
//! the trajectories are bit for bit those of a run that keeps every point in memory), ≈ 170
//! bytes a point: ≈ 31 MB for 5 minutes of 20 birds.

use super::{Observed, PointSource, TrackPoint};
use crate::{Error, Result};
use nalgebra::{Matrix3, Point2, Point3, Vector3};
use std::os::unix::fs::FileExt;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};

/// Points written by one call of [`PointSpill::write`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Segment {
    offset: u64,
    bytes: u64,
    /// Number of points in it.
    pub points: usize,
}

/// A fragment's points in the spill, oldest first; they come before its in-memory points.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Spilled {
    pub segments: Vec<Segment>,
    /// Points in the segments, summed.
    pub points: usize,
    /// The fragment's first point (gap closing needs it while the rest is on disk).
    pub first: Option<TrackPoint>,
}

impl Spilled {
    fn push(&mut self, segment: Segment, first: &TrackPoint) {
        if self.first.is_none() {
            self.first = Some(first.clone());
        }
        self.points += segment.points;
        self.segments.push(segment);
    }
}

#[derive(Debug, Default)]
struct Inner {
    /// Where the file is made (the system's temporary folder when `None`).
    dir: Option<PathBuf>,
    file: Option<std::fs::File>,
    len: u64,
}

/// The spill file of one tracker (clones share it).
#[derive(Debug, Clone, Default)]
pub struct PointSpill {
    inner: Arc<Mutex<Inner>>,
}

fn spill_error(dir: Option<&PathBuf>, source: std::io::Error) -> Error {
    let path = dir.cloned().unwrap_or_else(std::env::temp_dir).join("(the tracker's unlinked temporary point file)");
    Error::Write { path, source }
}

impl PointSpill {
    /// A spill whose file will be made in `dir` (created if missing).
    pub fn in_dir(dir: impl Into<PathBuf>) -> Self {
        let inner = Inner { dir: Some(dir.into()), ..Inner::default() };
        Self { inner: Arc::new(Mutex::new(inner)) }
    }

    /// Moves `points` to the spill, recorded in `spilled`.
    pub fn write(&self, points: Vec<TrackPoint>, spilled: &mut Spilled) -> Result<()> {
        let Some(first) = points.first() else { return Ok(()) };
        let mut buf = Vec::with_capacity(points.len() * 96);
        for p in &points {
            encode(p, &mut buf);
        }
        let mut inner = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        if inner.file.is_none() {
            let file = match &inner.dir {
                Some(dir) => std::fs::create_dir_all(dir).and_then(|_| tempfile::tempfile_in(dir)),
                None => tempfile::tempfile(),
            };
            inner.file = Some(file.map_err(|e| spill_error(inner.dir.as_ref(), e))?);
        }
        let offset = inner.len;
        if let Some(file) = &inner.file {
            file.write_all_at(&buf, offset).map_err(|e| spill_error(inner.dir.as_ref(), e))?;
        }
        inner.len += buf.len() as u64;
        spilled.push(Segment { offset, bytes: buf.len() as u64, points: points.len() }, first);
        Ok(())
    }

    /// Appends the points of `spilled` to `out`, oldest first.
    pub fn read(&self, spilled: &Spilled, out: &mut Vec<TrackPoint>) -> Result<()> {
        if spilled.segments.is_empty() {
            return Ok(());
        }
        let inner = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let dir = inner.dir.as_ref();
        let read_error =
            |message: &str| spill_error(dir, std::io::Error::new(std::io::ErrorKind::InvalidData, message.to_string()));
        let file = inner.file.as_ref().ok_or_else(|| read_error("points were spilled but the file is gone"))?;
        out.reserve(spilled.points);
        for s in &spilled.segments {
            let mut buf = vec![0u8; s.bytes as usize];
            file.read_exact_at(&mut buf, s.offset).map_err(|e| spill_error(dir, e))?;
            let mut r = Reader { buf: &buf, at: 0 };
            for _ in 0..s.points {
                out.push(decode(&mut r).ok_or_else(|| read_error("a spilled point could not be read back"))?);
            }
        }
        Ok(())
    }

    /// Bytes written so far.
    pub fn bytes(&self) -> u64 {
        self.inner.lock().map(|i| i.len).unwrap_or(0)
    }
}

fn put(buf: &mut Vec<u8>, v: f64) {
    buf.extend_from_slice(&v.to_le_bytes());
}

fn encode(p: &TrackPoint, buf: &mut Vec<u8>) {
    buf.extend_from_slice(&p.frame.to_le_bytes());
    for v in p.position_m.iter().chain(p.velocity_m_per_s.iter()) {
        put(buf, *v);
    }
    buf.extend_from_slice(&p.n_views.to_le_bytes());
    match p.reproj_px {
        Some(r) => {
            buf.push(1);
            put(buf, r);
        }
        None => buf.push(0),
    }
    buf.push(match p.source {
        PointSource::Triangulated => 0,
        PointSource::SingleView => 1,
        PointSource::Coasted => 2,
        PointSource::Bridged => 3,
    });
    buf.extend_from_slice(&(p.observed.len() as u32).to_le_bytes());
    for o in &p.observed {
        match o {
            Observed::Point { position, covariance } => {
                buf.push(0);
                for v in position.iter().chain(covariance.iter()) {
                    put(buf, *v);
                }
            }
            Observed::Pixel { camera_index, pixel } => {
                buf.push(1);
                buf.extend_from_slice(&(*camera_index as u64).to_le_bytes());
                put(buf, pixel.x);
                put(buf, pixel.y);
            }
        }
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn bytes<const N: usize>(&mut self) -> Option<[u8; N]> {
        let b = self.buf.get(self.at..self.at + N)?.try_into().ok()?;
        self.at += N;
        Some(b)
    }
    fn f64(&mut self) -> Option<f64> {
        self.bytes::<8>().map(f64::from_le_bytes)
    }
    fn u8(&mut self) -> Option<u8> {
        self.bytes::<1>().map(|b| b[0])
    }
    fn vec3(&mut self) -> Option<Vector3<f64>> {
        Some(Vector3::new(self.f64()?, self.f64()?, self.f64()?))
    }
}

fn decode(r: &mut Reader<'_>) -> Option<TrackPoint> {
    let frame = i64::from_le_bytes(r.bytes::<8>()?);
    let position_m = Point3::from(r.vec3()?);
    let velocity_m_per_s = r.vec3()?;
    let n_views = u32::from_le_bytes(r.bytes::<4>()?);
    let reproj_px = match r.u8()? {
        0 => None,
        _ => Some(r.f64()?),
    };
    let source = match r.u8()? {
        0 => PointSource::Triangulated,
        1 => PointSource::SingleView,
        2 => PointSource::Coasted,
        _ => PointSource::Bridged,
    };
    let n = u32::from_le_bytes(r.bytes::<4>()?) as usize;
    let mut observed = Vec::with_capacity(n);
    for _ in 0..n {
        observed.push(match r.u8()? {
            0 => {
                let position = Point3::from(r.vec3()?);
                let mut covariance = Matrix3::zeros();
                for v in covariance.iter_mut() {
                    *v = r.f64()?;
                }
                Observed::Point { position, covariance }
            }
            _ => {
                let camera_index = u64::from_le_bytes(r.bytes::<8>()?) as usize;
                Observed::Pixel { camera_index, pixel: Point2::new(r.f64()?, r.f64()?) }
            }
        });
    }
    Some(TrackPoint { frame, position_m, velocity_m_per_s, n_views, reproj_px, source, observed })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spilled_points_read_back_bit_for_bit() {
        let point = |frame: i64, observed: Vec<Observed>, source, reproj_px| TrackPoint {
            frame,
            position_m: Point3::new(0.1 * frame as f64, -2.5e-7, 1.0 / 3.0),
            velocity_m_per_s: Vector3::new(f64::MIN_POSITIVE, -0.0, 7.25),
            n_views: frame as u32 % 6,
            reproj_px,
            source,
            observed,
        };
        let cov = Matrix3::new(1e-4, 2e-6, 3e-6, 2e-6, 5e-4, 0.0, 3e-6, 0.0, 9e-4);
        let a: Vec<TrackPoint> = (0..40)
            .map(|f| match f % 4 {
                0 => point(
                    f,
                    vec![Observed::Point { position: Point3::new(1.0, 2.0, f as f64), covariance: cov }],
                    PointSource::Triangulated,
                    Some(0.1 + f as f64),
                ),
                1 => point(
                    f,
                    vec![
                        Observed::Pixel { camera_index: 3, pixel: Point2::new(10.5, 1079.25) },
                        Observed::Pixel { camera_index: 0, pixel: Point2::new(-1.0, 2.0) },
                    ],
                    PointSource::SingleView,
                    Some(2.5),
                ),
                2 => point(f, Vec::new(), PointSource::Coasted, None),
                _ => point(f, Vec::new(), PointSource::Bridged, None),
            })
            .collect();
        let spill = PointSpill::default();
        let mut first = Spilled::default();
        let mut second = Spilled::default();
        spill.write(a[..25].to_vec(), &mut first).unwrap();
        spill.write(a[..10].to_vec(), &mut second).unwrap();
        spill.write(a[25..].to_vec(), &mut first).unwrap();
        assert_eq!((first.points, first.segments.len()), (40, 2));
        assert_eq!(first.first.as_ref(), Some(&a[0]));
        let mut back = Vec::new();
        spill.read(&first, &mut back).unwrap();
        assert_eq!(back, a);
        let mut back = vec![a[39].clone()];
        spill.read(&second, &mut back).unwrap();
        assert_eq!(back.len(), 11);
        assert_eq!(&back[1..], &a[..10]);
        assert!(spill.bytes() > 0);

        // In a folder of its own choosing, created if missing, and unlinked at once.
        let dir = tempfile::tempdir().unwrap();
        let spill = PointSpill::in_dir(dir.path().join("runs"));
        let mut s = Spilled::default();
        spill.write(a.clone(), &mut s).unwrap();
        assert!(dir.path().join("runs").is_dir());
        assert_eq!(std::fs::read_dir(dir.path().join("runs")).unwrap().count(), 0, "no file left to see");
        let mut back = Vec::new();
        spill.read(&s, &mut back).unwrap();
        assert_eq!(back, a);
        // A folder that cannot be made is an error naming it.
        let blocked = dir.path().join("a-file");
        std::fs::write(&blocked, b"x").unwrap();
        let err = PointSpill::in_dir(blocked.join("runs")).write(a, &mut Spilled::default()).unwrap_err();
        assert!(err.to_string().contains("a-file"), "{err}");
    }
}
