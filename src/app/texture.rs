//! The image texture: created once per image size, then updated in place with the
//! rectangle each refinement step changed (`TextureHandle::set_partial`).

use super::worker::FrameUpdate;
use egui::{Color32, ColorImage, TextureHandle, TextureOptions};

/// How the picture is sampled when it is not drawn one texel per screen pixel (a picture of
/// fixed size, a scene file's): scaled smoothly, not in squares.
const SCALED: TextureOptions = TextureOptions::LINEAR;

/// How it is sampled one texel per screen pixel (the render follows the panel's physical
/// pixels): the same picture, and a software GL paints it in about 0.8× the time of
/// [`SCALED`] (one texel read a pixel instead of four).
const ONE_TO_ONE: TextureOptions = TextureOptions::NEAREST;

/// The texture the central panel shows.
#[derive(Default)]
pub struct ImageTexture {
    handle: Option<TextureHandle>,
    /// Updates applied (partial or whole), for the status and tests.
    pub updates: u64,
    /// The picture as last uploaded, to upload again when the sampling changes.
    image: Option<ColorImage>,
    /// Drawn one texel per screen pixel (sampled with [`ONE_TO_ONE`]).
    one_to_one: bool,
}

impl ImageTexture {
    /// The texture, once the first pixels arrived.
    pub fn handle(&self) -> Option<&TextureHandle> {
        self.handle.as_ref()
    }

    /// The sampling of the texture's uploads.
    fn options(&self) -> TextureOptions {
        if self.one_to_one { ONE_TO_ONE } else { SCALED }
    }

    /// Copies `frame`'s pixels into the texture, creating it (black) when the size changed.
    pub fn update(&mut self, ctx: &egui::Context, frame: &FrameUpdate) {
        let size = [frame.size.0 as usize, frame.size.1 as usize];
        let r = frame.rect;
        let part_size = [r.width as usize, r.height as usize];
        if r.is_empty() || frame.rgba.len() != part_size[0] * part_size[1] * 4 {
            return;
        }
        let options = self.options();
        let handle = match &mut self.handle {
            Some(h) if h.size() == size => h,
            slot => {
                let blank = ColorImage::filled(size, Color32::BLACK);
                self.image = Some(blank.clone());
                slot.insert(ctx.load_texture("sfpview-render", blank, options))
            }
        };
        let part = ColorImage::from_rgba_unmultiplied(part_size, &frame.rgba);
        if let Some(image) = &mut self.image {
            let (x0, y0) = (r.x as usize, r.y as usize);
            for (y, row) in part.pixels.chunks_exact(part_size[0]).enumerate() {
                let start = (y0 + y) * size[0] + x0;
                image.pixels[start..start + part_size[0]].copy_from_slice(row);
            }
        }
        if part_size == size {
            handle.set(part, options);
        } else {
            handle.set_partial([r.x as usize, r.y as usize], part, options);
        }
        self.updates += 1;
    }

    /// The picture is drawn one texel per screen pixel (`true`) or scaled: when that changes,
    /// the texture is uploaded again with the sampling that suits it.
    pub fn set_one_to_one(&mut self, one_to_one: bool) {
        if one_to_one == self.one_to_one {
            return;
        }
        self.one_to_one = one_to_one;
        let options = self.options();
        if let (Some(handle), Some(image)) = (&mut self.handle, &self.image) {
            handle.set(image.clone(), options);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::refine::Rect;

    /// The last image the texture manager was asked to upload for `handle`, and its sampling.
    fn last_upload(ctx: &egui::Context, handle: &TextureHandle) -> (ColorImage, TextureOptions) {
        let delta = ctx.tex_manager().write().take_delta();
        let last = delta.set[&handle.id()].last().cloned().expect("an upload");
        assert!(last.pos.is_none(), "a whole-image upload");
        match last.image {
            egui::ImageData::Color(image) => ((*image).clone(), last.options),
        }
    }

    #[test]
    fn the_sampling_follows_the_scale_and_a_change_uploads_the_picture_again() {
        let ctx = egui::Context::default();
        let mut texture = ImageTexture::default();
        let (w, h) = (4u32, 3u32);
        let whole: Vec<u8> = (0..w * h * 4).map(|i| (i * 7 % 251) as u8).collect();
        texture.update(
            &ctx,
            &FrameUpdate {
                size: (w, h),
                rect: Rect::full(w, h),
                rgba: whole.clone(),
            },
        );
        // A partial update of one pixel, then the picture drawn one to one.
        texture.update(
            &ctx,
            &FrameUpdate {
                size: (w, h),
                rect: Rect {
                    x: 2,
                    y: 1,
                    width: 1,
                    height: 1,
                },
                rgba: vec![9, 8, 7, 255],
            },
        );
        texture.set_one_to_one(true);
        let handle = texture.handle().expect("a texture").clone();
        let (image, options) = last_upload(&ctx, &handle);
        assert_eq!(options, TextureOptions::NEAREST);
        let mut expected = ColorImage::from_rgba_unmultiplied([4, 3], &whole);
        expected.pixels[w as usize + 2] = Color32::from_rgb(9, 8, 7);
        assert_eq!(image.pixels, expected.pixels);
        // Scaled again: linear, the same pixels; no change, no upload.
        texture.set_one_to_one(false);
        let (image, options) = last_upload(&ctx, &handle);
        assert_eq!(options, TextureOptions::LINEAR);
        assert_eq!(image.pixels, expected.pixels);
        texture.set_one_to_one(false);
        assert!(ctx.tex_manager().write().take_delta().set.is_empty());
    }
}
