//! Defaults that look right on a new stack: the colour-blind-safe colours offered for a
//! channel, and a table as bright as the specimen looks (not a white sheet).

use super::SfpApp;
use crate::scene::Table;
use crate::scene::defaults::{default_channel_color, default_table};

/// The colour-blind-safe colours offered for a channel: Okabe–Ito (in the order
/// [`default_channel_color`] hands them out), the magenta/green pair, white.
pub fn palette() -> Vec<(&'static str, [f64; 3])> {
    let okabe_ito = [
        "Orange",
        "Sky blue",
        "Bluish green",
        "Yellow",
        "Blue",
        "Vermillion",
        "Reddish purple",
    ];
    let mut colours: Vec<(&'static str, [f64; 3])> = okabe_ito
        .iter()
        .enumerate()
        .map(|(i, &name)| (name, default_channel_color(i, okabe_ito.len())))
        .collect();
    colours.push(("Magenta", [1.0, 0.0, 1.0]));
    colours.push(("Green", [0.0, 1.0, 0.0]));
    colours.push(("White", [1.0, 1.0, 1.0]));
    colours
}

/// The table's albedo as a share of the specimen's brightness ([`specimen_brightness`]): the
/// table is clearly darker than the specimen's bright parts, so the specimen stands out
/// against it, and bright enough for the shadow on it to show.
pub const TABLE_SHARE_OF_SPECIMEN: f64 = 0.5;

/// The table a user turns on: the default geometry, with an albedo of
/// [`TABLE_SHARE_OF_SPECIMEN`] of the specimen's brightness in the exact picture (the 90th
/// percentile of the brightest channel over the pixels that show something), so the table
/// does not outshine the specimen; 0.3 before the first exact picture.
pub fn default_table_for(app: &SfpApp) -> Table {
    let Some(doc) = &app.doc else {
        return default_table([1.0; 3]);
    };
    let mut table = default_table(doc.volume.extent_um());
    let grey = app
        .worker
        .exact()
        .and_then(|e| specimen_brightness(&e.image.rgb, doc.state.scene.background))
        .map_or(0.3, |b| TABLE_SHARE_OF_SPECIMEN * b);
    table.albedo = [grey.clamp(0.05, 0.8); 3];
    table
}

/// The 90th percentile of `max(r, g, b)` over the pixels that differ from `background` by
/// more than one 8-bit step; `None` when no pixel does.
pub fn specimen_brightness(rgb: &[[f32; 3]], background: [f64; 3]) -> Option<f64> {
    let mut values: Vec<f32> = rgb
        .iter()
        .filter(|p| {
            p.iter()
                .zip(background)
                .any(|(&c, b)| (f64::from(c) - b).abs() > 1.0 / 255.0)
        })
        .map(|p| p[0].max(p[1]).max(p[2]))
        .collect();
    if values.is_empty() {
        return None;
    }
    let k = ((values.len() - 1) as f64 * 0.9).round() as usize;
    let (_, v, _) = values.select_nth_unstable_by(k, f32::total_cmp);
    Some(f64::from(*v))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_palette_is_the_colour_blind_safe_set() {
        let p = palette();
        assert_eq!(p.len(), 10);
        assert_eq!(p[0], ("Orange", [0.902, 0.624, 0.0]));
        assert!(
            p.iter()
                .any(|&(n, c)| n == "Magenta" && c == [1.0, 0.0, 1.0])
        );
    }

    #[test]
    fn the_specimen_brightness_ignores_the_background() {
        let mut rgb = vec![[0.0f32; 3]; 100];
        for (i, p) in rgb.iter_mut().enumerate().take(10) {
            *p = [0.05 * i as f32, 0.0, 0.0];
        }
        // Nine pixels differ from black: 0.05 … 0.45; the 90th percentile is 0.40.
        let b = specimen_brightness(&rgb, [0.0; 3]).unwrap();
        assert!((b - 0.4).abs() < 1e-6, "{b}");
        assert!(specimen_brightness(&[[0.0; 3]; 4], [0.0; 3]).is_none());
    }
}
