//! ImageJ hyperstack metadata: the `ImageJ=…` ImageDescription of the first page.
//!
//! The description is `key=value` lines: `images`, `channels`, `slices`, `frames` give the
//! hyperstack shape (pages in the order C fastest, then Z, then T), `unit` (with `yunit`,
//! `zunit` when they differ) and `spacing` give the calibration together with the
//! XResolution/YResolution tags (pixels per unit), SPEC §1.

use super::units::um_per_unit;

/// What an ImageJ description says.
#[derive(Clone, Debug, PartialEq)]
pub struct ImageJMeta {
    /// `images=`: total planes in the file (C·Z·T).
    pub images: Option<usize>,
    /// `channels=` (1 when absent).
    pub channels: usize,
    /// `slices=` (absent: what is left of `images` after channels and frames).
    pub slices: usize,
    /// `frames=` (1 when absent).
    pub frames: usize,
    /// `unit=` as written.
    pub unit: Option<String>,
    /// `yunit=` as written (ImageJ writes it only when it differs from `unit`).
    pub yunit: Option<String>,
    /// `zunit=` as written.
    pub zunit: Option<String>,
    /// `spacing=`: the z step, in `zunit` (or `unit`).
    pub spacing: Option<f64>,
}

/// Is this an ImageJ description?
pub fn is_imagej(description: &str) -> bool {
    description.trim_start().starts_with("ImageJ=")
}

/// Parse an ImageJ description. Counts that are absent, zero or not numbers count as absent.
pub fn parse(description: &str) -> ImageJMeta {
    let mut images = None;
    let mut channels = None;
    let mut slices = None;
    let mut frames = None;
    let mut unit = None;
    let mut yunit = None;
    let mut zunit = None;
    let mut spacing = None;
    for line in description.lines() {
        let Some((key, value)) = line.split_once('=') else {
            continue;
        };
        let value = value.trim();
        let count = || value.parse::<usize>().ok().filter(|&n| n > 0);
        match key.trim() {
            "images" => images = count(),
            "channels" => channels = count(),
            "slices" => slices = count(),
            "frames" => frames = count(),
            "unit" => unit = Some(value.to_owned()),
            "yunit" => yunit = Some(value.to_owned()),
            "zunit" => zunit = Some(value.to_owned()),
            "spacing" => {
                spacing = value
                    .parse::<f64>()
                    .ok()
                    .filter(|s| s.is_finite() && *s > 0.0);
            }
            _ => {}
        }
    }
    let channels = channels.unwrap_or(1);
    let frames = frames.unwrap_or(1);
    let slices = slices.unwrap_or_else(|| {
        images
            .map(|n| n / channels.saturating_mul(frames).max(1))
            .filter(|&z| z > 0)
            .unwrap_or(1)
    });
    ImageJMeta {
        images,
        channels,
        slices,
        frames,
        unit,
        yunit,
        zunit,
        spacing,
    }
}

impl ImageJMeta {
    /// Voxel size in µm (SPEC §1): x = 1/XResolution, y = 1/YResolution in `unit`
    /// (a missing resolution counts as 1 pixel per unit, as ImageJ does), z = `spacing` in
    /// `zunit` (absent: 1 unit). `None` when no known length unit is given.
    pub fn voxel_size_um(
        &self,
        x_resolution: Option<f64>,
        y_resolution: Option<f64>,
    ) -> Option<[f64; 3]> {
        let unit = self.unit.as_deref()?;
        let fx = um_per_unit(unit)?;
        let fy = self.yunit.as_deref().and_then(um_per_unit).unwrap_or(fx);
        let fz = self.zunit.as_deref().and_then(um_per_unit).unwrap_or(fx);
        let sx = fx / x_resolution.unwrap_or(1.0);
        let sy = fy / y_resolution.or(x_resolution).unwrap_or(1.0);
        let sz = fz * self.spacing.unwrap_or(1.0);
        Some([sx, sy, sz])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hyperstack_shape_and_calibration() {
        let d = "ImageJ=1.54f\nimages=48\nchannels=2\nslices=24\nhyperstack=true\nmode=composite\nunit=micron\nspacing=0.5\nloop=false\n";
        assert!(is_imagej(d));
        let m = parse(d);
        assert_eq!(
            (m.images, m.channels, m.slices, m.frames),
            (Some(48), 2, 24, 1)
        );
        let v = m.voxel_size_um(Some(10.0), Some(10.0)).unwrap();
        assert!((v[0] - 0.1).abs() < 1e-12 && (v[1] - 0.1).abs() < 1e-12);
        assert_eq!(v[2], 0.5);
    }

    #[test]
    fn slices_follow_from_images_and_spacing_defaults_to_one_unit() {
        let m = parse("ImageJ=1.11a\nimages=6\nchannels=2\nframes=3\nunit=nm\n");
        assert_eq!((m.channels, m.slices, m.frames), (2, 1, 3));
        let v = m.voxel_size_um(Some(0.01), None).unwrap();
        assert!((v[0] - 0.1).abs() < 1e-12 && (v[1] - 0.1).abs() < 1e-12);
        assert!((v[2] - 1e-3).abs() < 1e-15);
    }

    #[test]
    fn escaped_micro_sign_and_no_unit() {
        let m = parse("ImageJ=1.53t\nimages=17\nslices=17\nunit=\\u00B5m\nspacing=0.4\n");
        let v = m.voxel_size_um(Some(2.0), Some(2.0)).unwrap();
        assert_eq!(v, [0.5, 0.5, 0.4]);
        assert_eq!(
            parse("ImageJ=1.53t\nimages=3\n").voxel_size_um(Some(2.0), None),
            None
        );
        assert_eq!(
            parse("ImageJ=1\nunit=pixel\n").voxel_size_um(Some(2.0), None),
            None
        );
    }
}
