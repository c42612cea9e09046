//! Builds the small C shim over the system FFmpeg (`native/ffvideo.c`): frame-accurate seeking
//! for the app's scrubbing, see `src/video/ffmpeg.rs`. The libraries are found with pkg-config.

fn main() {
    println!("cargo:rerun-if-changed=native/ffvideo.c");
    let mut build = cc::Build::new();
    build.file("native/ffvideo.c").warnings(true).flag_if_supported("-std=c11");
    for lib in ["libavformat", "libavcodec", "libavutil", "libswscale"] {
        let found = pkg_config::Config::new()
            .probe(lib)
            .unwrap_or_else(|e| panic!("{lib} not found ({e}); install libavformat-dev libavcodec-dev libavutil-dev libswscale-dev (scripts/setup.sh does)"));
        for dir in &found.include_paths {
            build.include(dir);
        }
    }
    build.compile("aviary_ffvideo");
}
