//! The frame scrubber: play/pause, step, first/last, go to a frame, and a slider over the
//! synchronized frames.

use egui::Ui;

pub struct ScrubberInput {
    pub frame: usize,
    pub count: usize,
    pub fps: f64,
    pub playing: bool,
    /// Every view shows the current frame.
    pub ready: bool,
}

/// The scrubber's own widget state.
#[derive(Debug, Clone, Default)]
pub struct ScrubberState {
    pub goto: String,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScrubberAction {
    TogglePlay,
    Step(i64),
    First,
    Last,
    Goto(usize),
}

pub fn scrubber_ui(ui: &mut Ui, input: &ScrubberInput, state: &mut ScrubberState) -> Vec<ScrubberAction> {
    let mut actions = Vec::new();
    ui.horizontal(|ui| {
        let enabled = input.count > 0;
        ui.add_enabled_ui(enabled, |ui| {
            if ui.button("First").on_hover_text("first frame (Home)").clicked() {
                actions.push(ScrubberAction::First);
            }
            if ui.button("Prev").on_hover_text("previous frame (Left arrow)").clicked() {
                actions.push(ScrubberAction::Step(-1));
            }
            let play = if input.playing { "Pause" } else { "Play" };
            if ui.add_sized([52.0, 20.0], egui::Button::new(play)).on_hover_text("play / pause (Space)").clicked() {
                actions.push(ScrubberAction::TogglePlay);
            }
            if ui.button("Next").on_hover_text("next frame (Right arrow)").clicked() {
                actions.push(ScrubberAction::Step(1));
            }
            if ui.button("Last").on_hover_text("last frame (End)").clicked() {
                actions.push(ScrubberAction::Last);
            }
            let edit = ui
                .add(egui::TextEdit::singleline(&mut state.goto).hint_text("frame").desired_width(56.0))
                .on_hover_text("type a frame number and press Enter");
            let enter = edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            if ui.button("Go to frame").clicked() || enter {
                if let Ok(f) = state.goto.trim().parse::<usize>() {
                    actions.push(ScrubberAction::Goto(f));
                }
            }
            let fps = if input.fps > 0.0 { input.fps } else { 30.0 };
            let status = if input.ready || input.count == 0 { "" } else { "  decoding" };
            let label = ui.label(format!(
                "frame {} / {}   t = {:.2} s{status}",
                input.frame,
                input.count.saturating_sub(1),
                input.frame as f64 / fps
            ));
            let mut f = input.frame;
            let max = input.count.saturating_sub(1);
            ui.spacing_mut().slider_width = (ui.available_width() - 12.0).max(100.0);
            let slider = ui.add(egui::Slider::new(&mut f, 0..=max).show_value(false)).labelled_by(label.id);
            if slider.changed() && f != input.frame {
                actions.push(ScrubberAction::Goto(f));
            }
        });
    });
    actions
}
