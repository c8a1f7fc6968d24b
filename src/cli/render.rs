//! `sfpview render`.

use super::VolumeSource;
use crate::illumination::{IllumMethod, IllumOptions};
use crate::refine::{Budget, Refiner};
use crate::render::{Counters, Image, Model, Renderer};
use crate::scene::Scene;
use crate::viewing::Interp;
use crate::volume::Volume;
use anyhow::Context as _;
use clap::{Args, ValueEnum};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// `--interp` values.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum InterpArg {
    Template,
    Nearest,
    Bilinear,
    Trilinear,
    Reference,
}

impl From<InterpArg> for Interp {
    fn from(a: InterpArg) -> Self {
        match a {
            InterpArg::Template => Self::Template,
            InterpArg::Nearest => Self::Nearest,
            InterpArg::Bilinear => Self::Bilinear,
            InterpArg::Trilinear => Self::Trilinear,
            InterpArg::Reference => Self::Reference,
        }
    }
}

/// `--illum` values.
#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum IllumArg {
    Template,
    Layer,
    Back,
    None,
}

impl From<IllumArg> for IllumMethod {
    fn from(a: IllumArg) -> Self {
        match a {
            IllumArg::Template => Self::Template,
            IllumArg::Layer => Self::Layer,
            IllumArg::Back => Self::Back,
            IllumArg::None => Self::None,
        }
    }
}

/// Arguments of `sfpview render` (SPEC §6); each overrides the scene file.
#[derive(Debug, Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub source: VolumeSource,
    /// Scene file (SPEC §7).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Output: `.png` (8-bit display image) or `.tif`/`.tiff` (32-bit float linear RGB).
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    #[arg(long)]
    pub width: Option<u32>,
    #[arg(long)]
    pub height: Option<u32>,
    /// Degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub yaw: Option<f64>,
    /// Degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub pitch: Option<f64>,
    #[arg(long)]
    pub zoom: Option<f64>,
    /// Pixels; positive moves the picture right.
    #[arg(long, allow_hyphen_values = true)]
    pub pan_x: Option<f64>,
    /// Pixels; positive moves the picture down.
    #[arg(long, allow_hyphen_values = true)]
    pub pan_y: Option<f64>,
    /// Sampling along view rays.
    #[arg(long, value_enum, default_value = "bilinear")]
    pub interp: InterpArg,
    /// How light fields are computed.
    #[arg(long, value_enum, default_value = "template")]
    pub illum: IllumArg,
    /// Illumination hit density: templates at N distinct sub-voxel offsets.
    #[arg(long, default_value_t = 1)]
    pub rho: u32,
    /// Light-buffer reduction: a light field R times coarser per axis.
    #[arg(long = "light-reduce", default_value_t = 1)]
    pub light_reduce: u32,
    /// Render through the adaptive refiner to convergence (equal to the plain render).
    #[arg(long)]
    pub progressive: bool,
}

/// What `-o` asks for, from its extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutputFormat {
    /// `.png`: the 8-bit display image.
    Png,
    /// `.tif` / `.tiff`: linear `exposure · I` as 32-bit float RGB.
    Tiff,
}

impl OutputFormat {
    /// The format of `path` by its extension (case-insensitive); anything else is an error
    /// naming the extension.
    pub fn from_path(path: &Path) -> anyhow::Result<Self> {
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("png") => Ok(Self::Png),
            Some("tif" | "tiff") => Ok(Self::Tiff),
            Some(other) => anyhow::bail!(
                "{}: unsupported output extension `.{other}` (use .png or .tif)",
                path.display()
            ),
            None => anyhow::bail!(
                "{}: the output needs an extension, .png or .tif",
                path.display()
            ),
        }
    }
}

/// Run `sfpview render`.
pub fn run(args: &RenderArgs) -> anyhow::Result<()> {
    // Refuse a bad output before doing any work.
    OutputFormat::from_path(&args.output)?;
    let volume = args.source.load()?;
    render_volume(args, volume)
}

/// The scene of `args` on `volume`: the scene file (or the defaults), then the CLI overrides.
pub fn scene_for(args: &RenderArgs, volume: &Volume) -> anyhow::Result<Scene> {
    let mut scene = match &args.scene {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("{}: cannot read the scene file", path.display()))?;
            crate::scene::json::parse(&text, volume).with_context(|| path.display().to_string())?
        }
        None => crate::scene::json::default_scene(volume),
    };
    let cam = &mut scene.camera;
    if let Some(w) = args.width {
        cam.width = w;
    }
    if let Some(h) = args.height {
        cam.height = h;
    }
    if let Some(y) = args.yaw {
        cam.yaw_deg = y;
    }
    if let Some(p) = args.pitch {
        cam.pitch_deg = p;
    }
    if let Some(z) = args.zoom {
        cam.zoom = z;
    }
    if let Some(x) = args.pan_x {
        cam.pan_x_px = x;
    }
    if let Some(y) = args.pan_y {
        cam.pan_y_px = y;
    }
    Ok(scene)
}

/// Render `volume` as `args` say and write `args.output` atomically (a temp file in the same
/// folder, renamed at the end: nothing is left behind on error).
pub fn render_volume(args: &RenderArgs, volume: Volume) -> anyhow::Result<()> {
    let format = OutputFormat::from_path(&args.output)?;
    let out = &args.output;
    let scene = scene_for(args, &volume)?;
    let camera = scene.camera;
    let illum = IllumOptions {
        method: args.illum.into(),
        rho: args.rho,
        light_reduce: args.light_reduce,
    };
    let model = Model::new(
        Arc::new(volume),
        scene,
        illum,
        Arc::new(Counters::default()),
    )
    .with_context(|| format!("{}: cannot render", out.display()))?;
    let renderer = Renderer::new(Arc::new(model), &camera, args.interp.into())
        .with_context(|| format!("{}: cannot render", out.display()))?;
    let image = if args.progressive {
        render_progressive(&renderer)
    } else {
        renderer.render_image()
    };
    write_image(&image, out, format).with_context(|| out.display().to_string())
}

/// The image of `renderer` through the adaptive refiner, stepped to convergence: every pixel
/// traced once, so it equals [`Renderer::render_image`] bit for bit.
pub fn render_progressive(renderer: &Renderer) -> Image {
    let mut refiner = Refiner::new(renderer);
    while !refiner.step(renderer, Budget::Rays(u64::MAX)).done {}
    let (width, height) = refiner.size();
    Image {
        width,
        height,
        rgb: refiner.linear().to_vec(),
    }
}

/// Write `image` to `path` as `format`, atomically.
pub fn write_image(image: &Image, path: &Path, format: OutputFormat) -> anyhow::Result<()> {
    let mut bytes = Vec::new();
    match format {
        OutputFormat::Png => {
            let encoder = image::codecs::png::PngEncoder::new(&mut bytes);
            image::ImageEncoder::write_image(
                encoder,
                &image.to_rgb8(),
                image.width,
                image.height,
                image::ExtendedColorType::Rgb8,
            )
            .context("cannot encode PNG")?;
        }
        OutputFormat::Tiff => {
            let data: Vec<f32> = image.rgb.iter().flatten().copied().collect();
            let mut enc = tiff::encoder::TiffEncoder::new(std::io::Cursor::new(&mut bytes))
                .context("cannot encode TIFF")?;
            enc.write_image::<tiff::encoder::colortype::RGB32Float>(
                image.width,
                image.height,
                &data,
            )
            .context("cannot encode TIFF")?;
        }
    }
    super::write_atomic(path, &bytes)
}
