//! `sfpview render`.

use super::VolumeSource;
use crate::error::RenderError;
use crate::illumination::{IllumMethod, IllumOptions};
use crate::refine::{Budget, Refiner};
use crate::render::{Counters, Image, Model, Renderer};
use crate::scene::file::CameraFile;
use crate::scene::{Camera, Scene};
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

/// Arguments of `sfpview render` (SPEC §6); each overrides the scene file. The camera options
/// follow the rules of their scene keys (`camera.width`, …: see `--help`), checked before
/// any work ([`RenderArgs::check_options`]).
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
    /// Image width, pixels (1..=16384).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height, pixels (1..=16384).
    #[arg(long)]
    pub height: Option<u32>,
    /// Degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub yaw: Option<f64>,
    /// Degrees.
    #[arg(long, allow_hyphen_values = true)]
    pub pitch: Option<f64>,
    /// Magnification (> 0); 1 fits the box diagonal into the shorter image side.
    #[arg(long, allow_hyphen_values = true)]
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
    /// Illumination hit density: templates at N distinct sub-voxel offsets (--illum template
    /// only).
    #[arg(long, default_value_t = 1)]
    pub rho: u32,
    /// Light-buffer reduction: a light field R times coarser per axis (not with --illum
    /// layer).
    #[arg(long = "light-reduce", default_value_t = 1)]
    pub light_reduce: u32,
    /// Render through the adaptive refiner to convergence (equal to the plain render).
    #[arg(long)]
    pub progressive: bool,
}

impl RenderArgs {
    /// The camera keys the options set (`None` where an option is absent).
    pub fn camera_keys(&self) -> CameraFile {
        CameraFile {
            yaw: self.yaw.into(),
            pitch: self.pitch.into(),
            zoom: self.zoom.into(),
            pan_x: self.pan_x.into(),
            pan_y: self.pan_y.into(),
            width: self.width.map(f64::from).into(),
            height: self.height.map(f64::from).into(),
        }
    }

    /// The illumination options (`--illum`, `--rho`, `--light-reduce`).
    pub fn illum_options(&self) -> IllumOptions {
        IllumOptions {
            method: self.illum.into(),
            rho: self.rho,
            light_reduce: self.light_reduce,
        }
    }

    /// Every option checked against its rule (the camera options against their scene keys'
    /// rules, the illumination options against `IllumOptions::validate`): an error names the
    /// option.
    pub fn check_options(&self) -> anyhow::Result<()> {
        super::camera_with_options(Camera::default(), &self.camera_keys(), super::option_of_key)?;
        self.illum_options().validate()?;
        Ok(())
    }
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
    // Refuse a bad output or option before doing any work.
    OutputFormat::from_path(&args.output)?;
    args.check_options()?;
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
        None => crate::scene::defaults::default_scene(volume),
    };
    scene.camera =
        super::camera_with_options(scene.camera, &args.camera_keys(), super::option_of_key)?;
    Ok(scene)
}

/// Render `volume` as `args` say and write `args.output` atomically (a temp file in the same
/// folder, renamed at the end: nothing is left behind on error).
pub fn render_volume(args: &RenderArgs, volume: Volume) -> anyhow::Result<()> {
    let format = OutputFormat::from_path(&args.output)?;
    let out = &args.output;
    args.check_options()
        .with_context(|| format!("{}: cannot render", out.display()))?;
    let scene = scene_for(args, &volume)?;
    let camera = scene.camera;
    check_image_memory(&camera, format, args.progressive, memory_budget_bytes())
        .with_context(|| format!("{}: cannot render", out.display()))?;
    let illum = args.illum_options();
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
    }
    .with_context(|| format!("{}: cannot render", out.display()))?;
    write_image(&image, out, format).with_context(|| out.display().to_string())
}

/// The memory budget the image buffers are checked against: the process's
/// ([`crate::memory::budget`]: available memory, RLIMIT_AS, the cgroup limit, or
/// `--memory-limit`).
pub fn memory_budget_bytes() -> u64 {
    crate::memory::budget().bytes
}

/// The most bytes the image buffers of one `render` of `camera` hold at once: per pixel,
/// the larger of
/// * rendering — the pixel list (8 B), the linear RGB image (12 B) and, while its rays are
///   traced, their Morton keys with their indices (8 B), the pixels in that order (8 B) and their values
///   (12 B); progressively, the
///   refiner's surface (refresh 2 B, linear 12 B, display 3 B; batches are bounded) and the
///   image copied out of it (12 B);
/// * writing — the image (12 B) and its encoding: for PNG the 8-bit copy (3 B) and the
///   encoded bytes (at most 3 B, up to twice that while their buffer grows); for TIFF the
///   flat f32 copy (12 B) and the encoded bytes (12 B, up to twice while growing).
pub fn image_bytes(camera: &Camera, format: OutputFormat, progressive: bool) -> u64 {
    let render_px: u64 = if progressive {
        2 + 12 + 3 + 12
    } else {
        8 + 12 + 8 + 8 + 12
    };
    let write_px: u64 = match format {
        OutputFormat::Png => 12 + 3 + 2 * 3,
        OutputFormat::Tiff => 12 + 12 + 2 * 12,
    };
    u64::from(camera.width) * u64::from(camera.height) * render_px.max(write_px)
}

/// Refuse an image whose buffers ([`image_bytes`]) exceed `budget_bytes`, before any of
/// them is allocated.
pub fn check_image_memory(
    camera: &Camera,
    format: OutputFormat,
    progressive: bool,
    budget_bytes: u64,
) -> anyhow::Result<()> {
    let needed = image_bytes(camera, format, progressive);
    if needed > budget_bytes {
        let gb = |b: u64| b as f64 / 1e9;
        anyhow::bail!(
            "a {}×{} image needs {:.2} GB to render and write; the memory budget is {:.2} GB: \
             use a smaller --width/--height",
            camera.width,
            camera.height,
            gb(needed),
            gb(budget_bytes)
        );
    }
    Ok(())
}

/// The image of `renderer` through the adaptive refiner, stepped to convergence: every pixel
/// traced once, so it equals [`Renderer::render_image`] bit for bit.
pub fn render_progressive(renderer: &Renderer) -> Result<Image, RenderError> {
    let mut refiner = Refiner::new(renderer)?;
    while !refiner.step(renderer, Budget::Rays(u64::MAX)).done {}
    let (width, height) = refiner.size();
    let linear = refiner.linear();
    Ok(Image {
        width,
        height,
        rgb: crate::memory::try_collect(linear.len(), linear.iter().copied(), "the image")?,
    })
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
