//! The desktop app driven headless through egui_kittest (rendered with wgpu on lavapipe).

use crate::common::repo;
use aviary::gui::AviaryApp;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;

fn open_encl4() -> Harness<'static, AviaryApp> {
    let mut harness = Harness::builder()
        .with_size([1200.0, 800.0])
        .build_ui_state(|ui, app: &mut AviaryApp| app.show(ui), AviaryApp::new(egui::Context::default()));
    harness.state_mut().open_project(repo().join("projects/encl4"));
    harness
}

fn wait_until(harness: &mut Harness<'static, AviaryApp>, what: &str, cond: impl Fn(&AviaryApp) -> bool) {
    let start = std::time::Instant::now();
    while !cond(harness.state()) {
        assert!(start.elapsed().as_secs() < 120, "timed out waiting for {what}");
        std::thread::sleep(std::time::Duration::from_millis(20));
        harness.step();
    }
}

#[test]
fn opens_the_real_project_and_steps_through_frames() {
    let mut harness = open_encl4();
    wait_until(&mut harness, "the project", |a| a.project().is_some());
    assert_eq!(harness.state().frame_count(), 100);
    wait_until(&mut harness, "first frames", |a| a.frames_ready());
    assert!(harness.state().messages.is_empty(), "{:?}", harness.state().messages);
    harness.key_press(egui::Key::ArrowRight);
    harness.step();
    assert_eq!(harness.state().frame, 1);
    harness.key_press(egui::Key::End);
    harness.step();
    assert_eq!(harness.state().frame, 99);
    wait_until(&mut harness, "last frames", |a| a.frames_ready());
    harness.get_by_label("Prev").click();
    harness.step();
    assert_eq!(harness.state().frame, 98);
}
