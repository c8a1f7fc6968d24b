//! Keyboard shortcuts (one table, used by the key handler, the menus and the help window) and
//! the help window.

use super::files::{self, FileAction};
use super::{ClickTool, Edit, ProbeEnd, SfpApp};
use egui::{Key, KeyboardShortcut, Modifiers};

/// What a shortcut does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    /// File → Open….
    Open,
    /// File → Open scene….
    OpenScene,
    /// File → Save image….
    SaveImage,
    /// File → Save scene….
    SaveScene,
    /// Back to yaw = pitch = 0, the stack's default zoom, no pan.
    ResetView,
    /// Place a new probe (click end a, then end b), or stop placing.
    ToggleProbe,
    /// Remove the probe.
    RemoveProbe,
    /// The table behind the volume on or off.
    ToggleTable,
    /// Full screen on or off.
    FullScreen,
    /// The help window.
    Help,
    /// Stop placing the probe.
    Cancel,
}

/// Every shortcut, most specific first (Shift-S before S), with what it does.
pub const SHORTCUTS: [(Command, KeyboardShortcut, &str); 12] = [
    (
        Command::OpenScene,
        KeyboardShortcut::new(Modifiers::COMMAND.plus(Modifiers::SHIFT), Key::O),
        "Open a scene file",
    ),
    (
        Command::Open,
        KeyboardShortcut::new(Modifiers::COMMAND, Key::O),
        "Open a stack",
    ),
    (
        Command::SaveScene,
        KeyboardShortcut::new(Modifiers::COMMAND.plus(Modifiers::SHIFT), Key::S),
        "Save the scene",
    ),
    (
        Command::SaveImage,
        KeyboardShortcut::new(Modifiers::COMMAND, Key::S),
        "Save the view image",
    ),
    (
        Command::ResetView,
        KeyboardShortcut::new(Modifiers::NONE, Key::R),
        "Reset the view",
    ),
    (
        Command::ResetView,
        KeyboardShortcut::new(Modifiers::NONE, Key::Home),
        "Reset the view",
    ),
    (
        Command::ToggleProbe,
        KeyboardShortcut::new(Modifiers::NONE, Key::P),
        "Place a probe: click end a, then end b (again: stop)",
    ),
    (
        Command::RemoveProbe,
        KeyboardShortcut::new(Modifiers::NONE, Key::Delete),
        "Remove the probe",
    ),
    (
        Command::ToggleTable,
        KeyboardShortcut::new(Modifiers::NONE, Key::T),
        "Table behind the volume on or off",
    ),
    (
        Command::FullScreen,
        KeyboardShortcut::new(Modifiers::NONE, Key::F11),
        "Full screen on or off",
    ),
    (
        Command::Help,
        KeyboardShortcut::new(Modifiers::NONE, Key::F1),
        "This help",
    ),
    (
        Command::Cancel,
        KeyboardShortcut::new(Modifiers::NONE, Key::Escape),
        "Stop placing the probe",
    ),
];

/// What the mouse does on the picture, for the help window and the picture's hint.
pub const MOUSE: [(&str, &str); 8] = [
    ("Drag", "Rotate the view"),
    ("Right- or middle-drag", "Pan"),
    ("Wheel", "Zoom"),
    ("Double-click", "Reset the view"),
    (
        "Click (placing the probe)",
        "Place end a, then end b, at the depth the picture shows",
    ),
    ("Drag an end (a or b)", "Move it parallel to the screen"),
    (
        "Shift-drag an end",
        "Move it in depth (down: away from you)",
    ),
    ("Wheel over an end", "Move it in depth"),
];

/// The shortcut of `command` as text ("Ctrl+O"), for menus and tooltips.
pub fn shortcut_text(ctx: &egui::Context, command: Command) -> String {
    SHORTCUTS
        .iter()
        .find(|(c, _, _)| *c == command)
        .map(|(_, s, _)| ctx.format_shortcut(s))
        .unwrap_or_default()
}

/// Runs the shortcuts pressed this frame (none while a text field has the keyboard).
pub fn handle_keys(app: &mut SfpApp, ctx: &egui::Context) {
    if ctx.egui_wants_keyboard_input() {
        return;
    }
    let pressed: Vec<Command> = ctx.input_mut(|i| {
        SHORTCUTS
            .iter()
            .filter(|(_, s, _)| i.consume_shortcut(s))
            .map(|(c, _, _)| *c)
            .collect()
    });
    for command in pressed {
        run(app, ctx, command);
    }
}

/// Does what `command` says.
pub fn run(app: &mut SfpApp, ctx: &egui::Context, command: Command) {
    match command {
        Command::Open => files::ask(app, FileAction::OpenStack),
        Command::OpenScene => files::ask(app, FileAction::OpenScene),
        Command::SaveImage => files::ask(app, FileAction::SaveImage),
        Command::SaveScene => files::ask(app, FileAction::SaveScene),
        Command::ResetView => app.edits.push(Edit::ResetView),
        Command::ToggleProbe => {
            app.tool = match app.tool {
                ClickTool::Navigate => ClickTool::PlaceProbe(ProbeEnd::A),
                ClickTool::PlaceProbe(_) => ClickTool::Navigate,
            };
        }
        Command::RemoveProbe => {
            app.tool = ClickTool::Navigate;
            app.edits.push(Edit::Probe(None));
        }
        Command::ToggleTable => {
            if let Some(doc) = &app.doc {
                let table = match doc.state.scene.table {
                    Some(_) => None,
                    None => Some(super::looks::default_table_for(app)),
                };
                app.edits.push(Edit::Table(table));
            }
        }
        Command::FullScreen => {
            let full = ctx.input(|i| i.viewport().fullscreen.unwrap_or(false));
            ctx.send_viewport_cmd(egui::ViewportCommand::Fullscreen(!full));
        }
        Command::Help => app.show_help = !app.show_help,
        Command::Cancel => app.tool = ClickTool::Navigate,
    }
}

/// The help window: the mouse on the picture and every shortcut.
pub fn help_window(app: &mut SfpApp, ctx: &egui::Context) {
    let mut open = app.show_help;
    egui::Window::new("Help")
        .open(&mut open)
        .resizable(false)
        .collapsible(false)
        .show(ctx, |ui| {
            ui.label(egui::RichText::new("On the picture").strong());
            egui::Grid::new("help mouse").striped(true).show(ui, |ui| {
                for (what, does) in MOUSE {
                    ui.label(what);
                    ui.label(does);
                    ui.end_row();
                }
            });
            ui.add_space(6.0);
            ui.label(egui::RichText::new("Keys").strong());
            egui::Grid::new("help keys").striped(true).show(ui, |ui| {
                for (_, shortcut, does) in &SHORTCUTS {
                    ui.label(ctx.format_shortcut(shortcut));
                    ui.label(*does);
                    ui.end_row();
                }
            });
            ui.add_space(6.0);
            ui.label(
                "The probe's end is placed where half of the light the pixel shows has \
                 been emitted along its ray (the median depth of what you see there).",
            );
        });
    app.show_help = open;
}
