//! The image texture: created once per image size, then updated in place with the
//! rectangle each refinement step changed (`TextureHandle::set_partial`).

use super::worker::FrameUpdate;
use egui::{Color32, ColorImage, TextureHandle, TextureOptions};

/// Linear filtering: the render follows the panel's physical pixels (one texel per screen
/// pixel), and a picture of fixed size (a scene file's) is scaled smoothly, not in squares.
const OPTIONS: TextureOptions = TextureOptions::LINEAR;

/// The texture the central panel shows.
#[derive(Default)]
pub struct ImageTexture {
    handle: Option<TextureHandle>,
    /// Updates applied (partial or whole), for the status and tests.
    pub updates: u64,
}

impl ImageTexture {
    /// The texture, once the first pixels arrived.
    pub fn handle(&self) -> Option<&TextureHandle> {
        self.handle.as_ref()
    }

    /// Copies `frame`'s pixels into the texture, creating it (black) when the size changed.
    pub fn update(&mut self, ctx: &egui::Context, frame: &FrameUpdate) {
        let size = [frame.size.0 as usize, frame.size.1 as usize];
        let handle = match &mut self.handle {
            Some(h) if h.size() == size => h,
            slot => slot.insert(ctx.load_texture(
                "sfpview-render",
                ColorImage::filled(size, Color32::BLACK),
                OPTIONS,
            )),
        };
        let r = frame.rect;
        let part_size = [r.width as usize, r.height as usize];
        if r.is_empty() || frame.rgba.len() != part_size[0] * part_size[1] * 4 {
            return;
        }
        let part = ColorImage::from_rgba_unmultiplied(part_size, &frame.rgba);
        if part_size == size {
            handle.set(part, OPTIONS);
        } else {
            handle.set_partial([r.x as usize, r.y as usize], part, OPTIONS);
        }
        self.updates += 1;
    }
}
