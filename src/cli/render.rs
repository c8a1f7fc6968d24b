//! `sfpview render`.

use super::VolumeSource;
use crate::illumination::IllumMethod;
use crate::viewing::Interp;
use clap::{Args, ValueEnum};
use std::path::PathBuf;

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

/// Run `sfpview render`.
pub fn run(_args: &RenderArgs) -> anyhow::Result<()> {
    anyhow::bail!("`sfpview render` is not implemented yet")
}
