//! Frame sources: the real encl4 clips, frame folders, and bad sources.

use crate::common::{repo, tempdir};
use aviary::project::{CameraSpec, Project};
use aviary::video::{check_sources, open_source, FrameFolder, VideoFile};
use opencv::core::{Mat, MatTraitConst, Scalar, CV_8UC3};
use opencv::prelude::*;

fn encl4() -> std::path::PathBuf {
    repo().join("projects/encl4")
}

fn same(a: &Mat, b: &Mat) -> bool {
    a.data_bytes().unwrap() == b.data_bytes().unwrap()
}

#[test]
fn real_clip_opens_with_its_frame_count_and_decodes_every_frame() {
    let mut v = VideoFile::open(&encl4().join("video/GoPro3.mp4")).unwrap();
    assert_eq!(v.info().frame_count, 100);
    assert_eq!((v.info().width, v.info().height), (1920, 1080));
    assert!((v.info().fps - 30.0).abs() < 0.01);
    assert_eq!(v.count_decodable_frames().unwrap(), 100);
}

use aviary::video::FrameSource;

#[test]
fn random_access_returns_the_same_frame_as_sequential_decoding() {
    let path = encl4().join("video/GoPro5.mp4");
    let mut seq = VideoFile::open(&path).unwrap();
    let frames: Vec<Mat> = (0..60).map(|i| seq.read(i).unwrap()).collect();
    let mut rnd = VideoFile::open(&path).unwrap();
    for &i in &[57usize, 3, 31, 0, 59, 12, 13, 45] {
        let f = rnd.read(i).unwrap();
        assert!(same(&f, &frames[i]), "frame {i} differs after a seek");
    }
    let err = rnd.read(100).unwrap_err().to_string();
    assert!(err.contains("past the end"), "{err}");
}

#[test]
fn missing_and_unreadable_videos_are_clear_errors() {
    let dir = tempdir();
    let err = open_source(&dir.path().join("nope.mp4")).err().unwrap().to_string();
    assert!(err.contains("file not found") && err.contains("nope.mp4"), "{err}");
    let junk = dir.path().join("junk.mp4");
    std::fs::write(&junk, b"this is not a video").unwrap();
    let err = open_source(&junk).err().unwrap().to_string();
    assert!(err.contains("junk.mp4"), "{err}");
}

fn write_frames(dir: &std::path::Path, numbers: &[usize]) {
    std::fs::create_dir_all(dir).unwrap();
    for &n in numbers {
        let img = Mat::new_rows_cols_with_default(48, 64, CV_8UC3, Scalar::all(n as f64)).unwrap();
        opencv::imgcodecs::imwrite_def(dir.join(format!("frame_{n:04}.png")), &img).unwrap();
    }
}

#[test]
fn frame_folders_and_patterns_read_in_order() {
    let dir = tempdir();
    write_frames(dir.path(), &[0, 1, 2, 3]);
    let mut f = FrameFolder::from_dir(dir.path()).unwrap();
    assert_eq!(f.info().frame_count, 4);
    assert_eq!(*f.read(2).unwrap().at_2d::<opencv::core::Vec3b>(0, 0).unwrap(), opencv::core::Vec3b::from([2, 2, 2]));
    let mut p = open_source(&dir.path().join("frame_%04d.png")).unwrap();
    assert_eq!(p.info().frame_count, 4);
    assert_eq!(*p.read(3).unwrap().at_2d::<opencv::core::Vec3b>(0, 0).unwrap(), opencv::core::Vec3b::from([3, 3, 3]));
}

#[test]
fn a_frame_folder_with_a_gap_is_refused() {
    let dir = tempdir();
    write_frames(dir.path(), &[0, 1, 2, 5, 6]);
    let err = FrameFolder::from_dir(dir.path()).err().unwrap().to_string();
    assert!(err.contains("gap") && err.contains("3..4"), "{err}");
    let err = open_source(&dir.path().join("frame_%04d.png")).err().unwrap().to_string();
    assert!(err.contains("gap") && err.contains("frame 3"), "{err}");
}

#[test]
fn sources_that_disagree_with_the_project_are_reported() {
    let dir = tempdir();
    write_frames(&dir.path().join("a"), &[0, 1, 2, 3, 4]);
    write_frames(&dir.path().join("b"), &[0, 1, 2]);
    let mut p = Project::create(dir.path(), "t").unwrap();
    p.spec.cameras = vec![
        CameraSpec {
            name: "a".into(),
            source: "a".into(),
            frame_offset: 0,
            fps: 30.0,
            width: 64,
            height: 48,
            in_runs: true,
        },
        CameraSpec {
            name: "b".into(),
            source: "b".into(),
            frame_offset: 0,
            fps: 30.0,
            width: 640,
            height: 480,
            in_runs: true,
        },
        CameraSpec {
            name: "c".into(),
            source: "missing.mp4".into(),
            frame_offset: 0,
            fps: 30.0,
            width: 64,
            height: 48,
            in_runs: true,
        },
    ];
    p.save().unwrap();
    let reports = check_sources(&p);
    assert!(
        reports[0].problems.iter().any(|m| m.contains("5 synchronized frames") && m.contains("shortest camera has 3")),
        "{:?}",
        reports[0].problems
    );
    assert!(
        reports[1].problems.iter().any(|m| m.contains("64×48") && m.contains("640×480")),
        "{:?}",
        reports[1].problems
    );
    assert!(reports[2].problems.iter().any(|m| m.contains("file not found")), "{:?}", reports[2].problems);
}

#[test]
fn fps_that_disagrees_with_the_project_is_reported() {
    let mut p = Project::open(&encl4()).unwrap();
    p.spec.cameras.truncate(1);
    p.spec.cameras[0].fps = 25.0;
    p.root = encl4();
    let reports = check_sources(&p);
    assert!(
        reports[0].problems.iter().any(|m| m.contains("30.000 fps") && m.contains("25.000")),
        "{:?}",
        reports[0].problems
    );
}

/// The FFmpeg reader the app scrubs with gives OpenCV's frames, byte for byte, in any order of
/// access (forward and backward seeks, short skips, the same frame again, sequential runs).
#[test]
fn the_seeking_reader_gives_opencv_frames_in_any_order() {
    use aviary::video::FfmpegVideo;
    let path = encl4().join("video/GoPro5.mp4");
    let mut seq = VideoFile::open(&path).unwrap();
    let frames: Vec<Mat> = (0..64).map(|i| seq.read(i).unwrap()).collect();
    for threads in [1, 2] {
        let mut v = FfmpegVideo::open(&path, threads).unwrap();
        assert_eq!(v.info().frame_count, seq.info().frame_count);
        assert_eq!((v.info().width, v.info().height), (seq.info().width, seq.info().height));
        assert!((v.info().fps - seq.info().fps).abs() < 1e-6);
        for &i in &[0usize, 1, 2, 57, 3, 31, 31, 32, 33, 40, 0, 59, 58, 60, 61, 12, 13, 45, 29, 30, 63] {
            let f = v.read(i).unwrap();
            assert!(same(&f, &frames[i]), "threads {threads}: frame {i} differs from OpenCV's");
        }
        let err = v.read(100).unwrap_err().to_string();
        assert!(err.contains("past the end") && err.contains("GoPro5.mp4"), "{err}");
    }
}

/// A seek decodes from the keyframe at or before the frame and skips what nothing refers to:
/// these clips have a keyframe every 30 frames, so no seek decodes more than half a GOP.
#[test]
fn a_seek_decodes_from_the_keyframe_and_skips_unreferenced_frames() {
    use aviary::video::FfmpegVideo;
    let mut v = FfmpegVideo::open(&encl4().join("video/GoPro3.mp4"), 1).unwrap();
    v.read(80).unwrap();
    v.read(60).unwrap(); // a keyframe: only it is decoded
    assert_eq!(v.last_read_cost().decoded_frames, 1, "{:?}", v.last_read_cost());
    assert_eq!(v.last_read_cost().seeks, 1);
    v.read(5).unwrap();
    let mut worst = 0;
    for i in [29usize, 59, 89, 58, 28] {
        v.read(i).unwrap();
        let cost = v.last_read_cost();
        assert_eq!(cost.seeks, 1, "frame {i}: {cost:?}");
        worst = worst.max(cost.decoded_frames);
    }
    // Frames 30..59 of a GOP: I, then P and referenced B frames; about half are never referenced.
    assert!(worst <= 18, "a seek to a GOP's last frames decoded {worst} frames");
    // Sequential reads go on without seeking once the reader is positioned.
    v.read(10).unwrap();
    v.read(11).unwrap();
    for i in 12..20 {
        v.read(i).unwrap();
        assert_eq!(v.last_read_cost(), aviary::video::ReadCost { decoded_frames: 1, seeks: 0 }, "frame {i}");
    }
}

#[test]
fn the_seeking_reader_names_the_file_of_a_missing_junk_or_truncated_video() {
    use aviary::video::{open_source_for_seeking, FfmpegVideo};
    let dir = tempdir();
    let err = FfmpegVideo::open(&dir.path().join("nope.mp4"), 1).err().unwrap().to_string();
    assert!(err.contains("file not found") && err.contains("nope.mp4"), "{err}");
    let junk = dir.path().join("junk.mp4");
    std::fs::write(&junk, b"this is not a video").unwrap();
    let err = FfmpegVideo::open(&junk, 1).err().unwrap().to_string();
    assert!(err.contains("junk.mp4"), "{err}");
    let err = open_source_for_seeking(&junk, 1).err().unwrap().to_string();
    assert!(err.contains("junk.mp4"), "{err}");
    // Cut a clip in the middle of its data: frames past the cut are errors, not panics, and the
    // frames before it still decode.
    let bytes = std::fs::read(encl4().join("video/GoPro3.mp4")).unwrap();
    let cut = dir.path().join("cut.mp4");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    if let Ok(mut v) = FfmpegVideo::open(&cut, 1) {
        let n = v.info().frame_count;
        let last = v.read(n - 1);
        assert!(last.is_err(), "frame {} of a half-cut clip decoded", n - 1);
        assert!(last.unwrap_err().to_string().contains("cut.mp4"));
        assert!(v.read(1).is_ok(), "an early frame of the cut clip does not decode");
    }
    // Frame folders and patterns keep their own reader.
    write_frames(&dir.path().join("f"), &[0, 1, 2]);
    let mut folder = open_source_for_seeking(&dir.path().join("f"), 1).unwrap();
    assert_eq!(folder.info().frame_count, 3);
    assert!(folder.read(2).is_ok());
}

/// Grey decoding (the luma plane, what `aviary run` reads) against OpenCV's BGR frame converted
/// to grey: the same frames, within a grey level almost everywhere, and SIFT finds the same
/// keypoints in the boxes of a real frame.
#[test]
fn grey_decoding_gives_opencv_s_grey_frames_within_a_level_and_the_same_keypoints() {
    use aviary::detect::DetectionTable;
    use aviary::features::FeatureExtractor;
    use aviary::video::FfmpegVideo;
    let grey_of = |bgr: &Mat| {
        let mut g = Mat::default();
        opencv::imgproc::cvt_color_def(bgr, &mut g, opencv::imgproc::COLOR_BGR2GRAY).unwrap();
        g
    };
    for camera in ["GoPro5", "GoPro4"] {
        let path = encl4().join(format!("video/{camera}.mp4"));
        let mut opencv_reader = VideoFile::open(&path).unwrap();
        let reference: Vec<Mat> = (0..60).map(|i| grey_of(&opencv_reader.read(i).unwrap())).collect();
        let mut grey = FfmpegVideo::open(&path, 1).unwrap();
        assert!(grey.decodes_grey());
        let mut diffs: Vec<i16> = Vec::new();
        // Mixed order: sequential runs, seeks back and forth, the same frame again.
        for &i in &[0usize, 1, 2, 29, 30, 31, 58, 59, 12, 12, 45, 3] {
            let mut frame = Mat::default();
            grey.read_grey_into(i, &mut frame).unwrap();
            assert_eq!((frame.typ(), frame.cols(), frame.rows()), (opencv::core::CV_8UC1, 1920, 1080));
            let (a, b) = (frame.data_bytes().unwrap(), reference[i].data_bytes().unwrap());
            diffs.extend(a.iter().zip(b).map(|(x, y)| *x as i16 - *y as i16));
        }
        // FFmpeg's BGR conversion (swscale's fixed-point tables) comes out about a grey level
        // darker than the standard expansion of luma; around that offset the two agree to
        // rounding and chroma upsampling.
        let n = diffs.len() as f64;
        let offset = diffs.iter().map(|&d| d as f64).sum::<f64>() / n;
        let spread = diffs.iter().map(|&d| (d as f64 - offset).abs()).sum::<f64>() / n;
        let rounded = offset.round() as i16;
        let far = diffs.iter().filter(|&&d| (d - rounded).abs() > 2).count() as f64 / n;
        eprintln!(
            "{camera}: grey - OpenCV grey: mean {offset:.3}, mean |d - mean| {spread:.3}, {:.4} % more than 2 levels off it",
            100.0 * far
        );
        assert!(offset.abs() < 2.0, "{camera}: mean difference {offset}");
        assert!(spread < 0.7, "{camera}: mean spread {spread}");
        assert!(far < 0.01, "{camera}: {far} of the pixels differ by more than 2 levels from the offset");
        // A grey frame after BGR reads of the same decoder is the same frame.
        let mut bgr = Mat::default();
        grey.read_into(40, &mut bgr).unwrap();
        let mut again = Mat::default();
        grey.read_grey_into(40, &mut again).unwrap();
        let mut fresh = Mat::default();
        FfmpegVideo::open(&path, 1).unwrap().read_grey_into(40, &mut fresh).unwrap();
        assert!(same(&again, &fresh), "{camera}: frame 40 differs between a fresh reader and one that read BGR");
    }
    // SIFT in the authors' GoPro4 boxes: keypoints of the grey-decoded frame against those of
    // OpenCV's BGR frame (converted crop by crop, as before grey decoding).
    let boxes = DetectionTable::load(&encl4().join("detections/GoPro4.csv")).unwrap();
    let config = aviary::config::FeatureConfig::default();
    let path = encl4().join("video/GoPro4.mp4");
    let mut opencv_reader = VideoFile::open(&path).unwrap();
    let mut grey = FfmpegVideo::open(&path, 1).unwrap();
    let (mut found, mut twins) = (0usize, 0usize);
    let mut grey_found = 0usize;
    for frame in [0usize, 25, 50, 75] {
        let dets = boxes.frame(frame);
        assert!(!dets.is_empty(), "GoPro4 frame {frame} has boxes");
        let bgr = opencv_reader.read(frame).unwrap();
        let mut g = Mat::default();
        grey.read_grey_into(frame, &mut g).unwrap();
        let a = FeatureExtractor::new(&config).unwrap().extract(&bgr, dets).unwrap();
        let b = FeatureExtractor::new(&config).unwrap().extract(&g, dets).unwrap();
        found += a.keypoints.len();
        grey_found += b.keypoints.len();
        for k in &a.keypoints {
            let twin = b.keypoints.iter().any(|t| {
                t.box_index == k.box_index
                    && (t.x_px - k.x_px).hypot(t.y_px - k.y_px) < 1.0
                    && (t.size_px / k.size_px - 1.0).abs() < 0.1
            });
            twins += twin as usize;
        }
    }
    let share = twins as f64 / found as f64;
    eprintln!("GoPro4 SIFT: {found} keypoints from BGR, {grey_found} from grey, {:.1} % with a twin", 100.0 * share);
    assert!(found > 200, "{found} keypoints");
    assert!(share > 0.85, "only {share} of the keypoints have a twin in the grey frame");
    assert!((grey_found as f64 / found as f64 - 1.0).abs() < 0.1, "{grey_found} against {found} keypoints");
}

/// Grey decoding of the pixel formats cameras write besides GoPro's 8-bit 4:2:0 limited range:
/// full-range 4:2:0 (phones, some action cameras), 4:2:2, 10-bit HEVC (newer GoPros) and MJPEG,
/// each re-encoded from GoPro5 with the system ffmpeg: within a grey level or two of OpenCV's grey.
#[test]
fn grey_decoding_handles_full_range_422_10_bit_and_mjpeg_clips() {
    use aviary::video::FfmpegVideo;
    let dir = tempdir();
    let source = encl4().join("video/GoPro5.mp4");
    let cases: [(&str, &[&str]); 4] = [
        ("fullrange.mp4", &["-c:v", "libx264", "-pix_fmt", "yuvj420p"]),
        ("y422.mp4", &["-c:v", "libx264", "-pix_fmt", "yuv422p"]),
        ("hevc10.mp4", &["-c:v", "libx265", "-pix_fmt", "yuv420p10le", "-x265-params", "log-level=error"]),
        ("mjpeg.avi", &["-c:v", "mjpeg", "-q:v", "3"]),
    ];
    for (name, codec) in cases {
        let clip = dir.path().join(name);
        let status = std::process::Command::new("ffmpeg")
            .args(["-v", "error", "-y", "-i"])
            .arg(&source)
            .args(["-frames:v", "6"])
            .args(codec)
            .arg(&clip)
            .status()
            .expect("ffmpeg runs (scripts/setup.sh installs it)");
        assert!(status.success(), "{name}: ffmpeg failed");
        let mut opencv_reader = VideoFile::open(&clip).unwrap();
        let mut grey = FfmpegVideo::open(&clip, 1).unwrap();
        let mut diffs: Vec<i16> = Vec::new();
        for i in [0usize, 5, 2, 3] {
            let mut reference = Mat::default();
            opencv::imgproc::cvt_color_def(
                &opencv_reader.read(i).unwrap(),
                &mut reference,
                opencv::imgproc::COLOR_BGR2GRAY,
            )
            .unwrap();
            let mut frame = Mat::default();
            grey.read_grey_into(i, &mut frame).unwrap();
            assert_eq!(frame.typ(), opencv::core::CV_8UC1, "{name}");
            let (a, b) = (frame.data_bytes().unwrap(), reference.data_bytes().unwrap());
            assert_eq!(a.len(), b.len(), "{name}");
            diffs.extend(a.iter().zip(b).map(|(x, y)| *x as i16 - *y as i16));
        }
        let n = diffs.len() as f64;
        let offset = diffs.iter().map(|&d| d as f64).sum::<f64>() / n;
        let spread = diffs.iter().map(|&d| (d as f64 - offset).abs()).sum::<f64>() / n;
        let far = diffs.iter().filter(|&&d| (d - offset.round() as i16).abs() > 2).count() as f64 / n;
        eprintln!(
            "{name}: grey - OpenCV grey: mean {offset:.3}, spread {spread:.3}, {:.4} % more than 2 off",
            100.0 * far
        );
        assert!(offset.abs() < 2.0 && spread < 0.7 && far < 0.01, "{name}: {offset} {spread} {far}");
    }
}

/// Reading every camera at once (the app's jump to a frame) gives each camera the frame that
/// reading them one after another gives, in the cameras' order, hands each frame to the
/// callback with its position, and a failed read fails only its own camera.
#[test]
fn reading_every_camera_at_once_gives_the_frames_of_reading_them_one_by_one() {
    use aviary::video::{open_source_for_seeking, read_each_at_once, seeking_threads, FrameSource};
    use std::sync::Mutex;
    let names = ["GoPro1", "GoPro2", "GoPro3", "GoPro4", "GoPro5"];
    let paths: Vec<_> = names.iter().map(|n| encl4().join(format!("video/{n}.mp4"))).collect();
    assert_eq!(seeking_threads(names.len()), 1);
    assert_eq!(seeking_threads(1), 0);
    let mut one_by_one: Vec<Box<dyn FrameSource>> =
        paths.iter().map(|p| open_source_for_seeking(p, 1).unwrap()).collect();
    let mut at_once: Vec<Box<dyn FrameSource>> =
        paths.iter().map(|p| open_source_for_seeking(p, seeking_threads(names.len())).unwrap()).collect();
    // Jumps forward, back and within a GOP, each camera to a different frame.
    for (jump, base) in [77usize, 12, 45, 46, 3].into_iter().enumerate() {
        let indices: Vec<usize> = (0..names.len()).map(|c| (base + 7 * c + jump) % 100).collect();
        let expected: Vec<Mat> = one_by_one.iter_mut().zip(&indices).map(|(s, &i)| s.read(i).unwrap()).collect();
        let seen = Mutex::new(Vec::new());
        let reads: Vec<(&mut dyn FrameSource, usize)> =
            at_once.iter_mut().zip(&indices).map(|(s, &i)| (s.as_mut() as &mut dyn FrameSource, i)).collect();
        let frames = read_each_at_once(reads, |k, frame| {
            seen.lock().unwrap().push(k);
            frame
        });
        let mut seen = seen.into_inner().unwrap();
        seen.sort();
        assert_eq!(seen, (0..names.len()).collect::<Vec<_>>(), "each read reaches the callback once");
        for (c, frame) in frames.into_iter().enumerate() {
            let frame = frame.unwrap();
            assert!(same(&frame, &expected[c]), "jump {jump}: {} frame {} differs", names[c], indices[c]);
        }
    }
    // A frame past the end of one video fails that camera alone, naming its file.
    let reads: Vec<(&mut dyn FrameSource, usize)> = at_once
        .iter_mut()
        .enumerate()
        .map(|(c, s)| (s.as_mut() as &mut dyn FrameSource, if c == 2 { 100 } else { 50 }))
        .collect();
    let frames = read_each_at_once(reads, |_, frame| frame);
    for (c, frame) in frames.iter().enumerate() {
        if c == 2 {
            let err = frame.as_ref().unwrap_err().to_string();
            assert!(err.contains("past the end") && err.contains("GoPro3.mp4"), "{err}");
        } else {
            let expected = one_by_one[c].read(50).unwrap();
            assert!(same(frame.as_ref().unwrap(), &expected), "{} frame 50 differs", names[c]);
        }
    }
}

/// A project in `dir` with one camera reading `source` (a path relative to `dir`).
fn one_camera_project(dir: &std::path::Path, source: &str, width: u32, height: u32) -> Project {
    let mut p = Project::create(dir, "proxies").unwrap();
    p.spec.cameras = vec![CameraSpec {
        name: "cam".into(),
        source: source.into(),
        frame_offset: 0,
        fps: 30.0,
        width,
        height,
        in_runs: true,
    }];
    p.save().unwrap();
    p
}

/// Peak signal-to-noise ratio of two 8-bit frames, dB (40 dB and more: visually the same).
fn psnr(a: &Mat, b: &Mat) -> f64 {
    let (a, b) = (a.data_bytes().unwrap(), b.data_bytes().unwrap());
    assert_eq!(a.len(), b.len());
    let mse = a.iter().zip(b).map(|(x, y)| ((*x as i32 - *y as i32) as f64).powi(2)).sum::<f64>() / a.len() as f64;
    10.0 * (255.0 * 255.0 / mse.max(1e-12)).log10()
}

/// A seeking proxy of a GoPro-style clip (B frames, a keyframe every 30 frames; ffmpeg's moving
/// test pattern, so that every frame differs from the next) holds every frame of its source in
/// order: frame i of the proxy is close to frame i of the source (PSNR ≥ 33 dB on this sharp
/// synthetic pattern; real footage is checked below) and far from frames i ± 1 (at least 6 dB
/// lower). Its seeks decode at most a keyframe's group of 8. Made again only when asked or
/// when the source changes; a damaged description names its file; cancelling leaves nothing.
#[test]
fn a_seeking_proxy_holds_every_frame_of_its_source_in_order_and_follows_the_source() {
    use aviary::video::proxy::{make_project_proxies, proxy_paths, proxy_state, ProxyOutcome, ProxyState};
    use aviary::video::FfmpegVideo;
    use std::sync::atomic::{AtomicBool, Ordering};
    let dir = tempdir();
    let clip = dir.path().join("clip.mp4");
    let status = std::process::Command::new("ffmpeg")
        .args(["-v", "error", "-y", "-f", "lavfi", "-i", "testsrc2=size=320x240:rate=30", "-frames:v", "75"])
        .args(["-c:v", "libx264", "-g", "30", "-bf", "3", "-pix_fmt", "yuv420p"])
        .arg(&clip)
        .status()
        .expect("ffmpeg runs (scripts/setup.sh installs it)");
    assert!(status.success());
    let project = one_camera_project(dir.path(), "clip.mp4", 320, 240);
    assert_eq!(proxy_state(dir.path(), "cam", &clip), ProxyState::Missing);
    let never = AtomicBool::new(false);
    let mut reports = Vec::new();
    let made =
        make_project_proxies(&project, &[], false, &mut |c, d, t| reports.push((c.to_string(), d, t)), &never).unwrap();
    let paths = proxy_paths(dir.path(), "cam");
    match &made[..] {
        [(name, ProxyOutcome::Made(r))] => {
            assert_eq!(name, "cam");
            assert_eq!((r.frames, &r.video), (75, &paths.video));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(reports.last(), Some(&("cam".to_string(), 75, 75)), "progress ends at every frame");
    assert_eq!(proxy_state(dir.path(), "cam", &clip), ProxyState::Ready(paths.video.clone()));

    let mut source = FfmpegVideo::open(&clip, 1).unwrap();
    let mut proxy = FfmpegVideo::open(&paths.video, 1).unwrap();
    assert_eq!(proxy.info().frame_count, 75);
    let originals: Vec<Mat> = (0..75).map(|i| source.read(i).unwrap()).collect();
    let mut worst_decoded = 0;
    for i in [74usize, 0, 37, 8, 15, 16, 59, 1, 73, 30, 29] {
        let frame = proxy.read(i).unwrap();
        worst_decoded = worst_decoded.max(proxy.last_read_cost().decoded_frames);
        let same = psnr(&frame, &originals[i]);
        assert!(same >= 33.0, "frame {i}: PSNR {same:.1} dB against its source frame");
        for j in [i.wrapping_sub(1), i + 1].into_iter().filter(|&j| j < 75) {
            let other = psnr(&frame, &originals[j]);
            assert!(
                other < same - 6.0,
                "frame {i} of the proxy: {same:.1} dB against frame {i}, {other:.1} against {j}"
            );
        }
    }
    assert!(worst_decoded <= 8, "a proxy seek decoded {worst_decoded} frames");

    // Asked again: ready, not remade; --force remakes it.
    let again = make_project_proxies(&project, &[], false, &mut |_, _, _| (), &never).unwrap();
    assert!(matches!(&again[..], [(_, ProxyOutcome::Ready(_))]), "{again:?}");
    let forced = make_project_proxies(&project, &[], true, &mut |_, _, _| (), &never).unwrap();
    assert!(matches!(&forced[..], [(_, ProxyOutcome::Made(_))]), "{forced:?}");

    // The source changes: the proxy is stale, and made again.
    let file = std::fs::File::options().write(true).open(&clip).unwrap();
    file.set_modified(std::time::SystemTime::now() + std::time::Duration::from_secs(5)).unwrap();
    drop(file);
    match proxy_state(dir.path(), "cam", &clip) {
        ProxyState::Stale(why) => assert!(why.contains("clip.mp4") && why.contains("changed"), "{why}"),
        other => panic!("{other:?}"),
    }
    let remade = make_project_proxies(&project, &[], false, &mut |_, _, _| (), &never).unwrap();
    assert!(matches!(&remade[..], [(_, ProxyOutcome::Made(_))]), "{remade:?}");

    // A damaged description: stale, naming the file.
    std::fs::write(&paths.description, "{ not json").unwrap();
    match proxy_state(dir.path(), "cam", &clip) {
        ProxyState::Stale(why) => assert!(why.contains("cam.json"), "{why}"),
        other => panic!("{other:?}"),
    }

    // Cancelled while encoding: no proxy, no partial file.
    let cancel = AtomicBool::new(false);
    let done = make_project_proxies(&project, &[], true, &mut |_, _, _| cancel.store(true, Ordering::Relaxed), &cancel)
        .unwrap();
    assert!(done.is_empty(), "{done:?}");
    assert_eq!(proxy_state(dir.path(), "cam", &clip), ProxyState::Missing);
    let left: Vec<_> = std::fs::read_dir(dir.path().join("proxies"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("partial"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// The real encl4 clip's proxy looks the same (PSNR ≥ 40 dB against its source in BGR) and a
/// frame folder is left alone.
#[test]
fn a_real_clip_s_proxy_looks_the_same_and_frame_folders_need_none() {
    use aviary::video::proxy::{make_project_proxies, proxy_paths, ProxyOutcome};
    use aviary::video::FfmpegVideo;
    let dir = tempdir();
    let clip = encl4().join("video/GoPro3.mp4");
    let project = one_camera_project(dir.path(), &clip.display().to_string(), 1920, 1080);
    let never = std::sync::atomic::AtomicBool::new(false);
    let made = make_project_proxies(&project, &["cam".to_string()], false, &mut |_, _, _| (), &never).unwrap();
    assert!(matches!(&made[..], [(_, ProxyOutcome::Made(r))] if r.frames == 100), "{made:?}");
    let mut source = FfmpegVideo::open(&clip, 0).unwrap();
    let mut proxy = FfmpegVideo::open(&proxy_paths(dir.path(), "cam").video, 0).unwrap();
    for i in [0usize, 41, 99] {
        let (a, b) = (proxy.read(i).unwrap(), source.read(i).unwrap());
        let d = psnr(&a, &b);
        eprintln!("encl4 GoPro3 frame {i}: proxy against source, PSNR {d:.2} dB");
        assert!(d >= 40.0, "frame {i}: {d} dB");
    }
    // A frame folder: nothing to make.
    let folder = dir.path().join("folder-project");
    write_frames(&folder.join("frames"), &[0, 1, 2]);
    let mut p = one_camera_project(&folder, "frames", 64, 48);
    p.spec.cameras[0].name = "folder".into();
    let outcome = make_project_proxies(&p, &[], false, &mut |_, _, _| (), &never).unwrap();
    assert_eq!(outcome, vec![("folder".to_string(), ProxyOutcome::FrameFolder)]);
    // An unknown camera is a clear error.
    let err = make_project_proxies(&p, &["nope".to_string()], false, &mut |_, _, _| (), &never).unwrap_err();
    assert!(err.to_string().contains("no camera named 'nope'"), "{err}");
}
