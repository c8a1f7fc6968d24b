//! The scene: how each material looks, the light, the camera, table and probe (SPEC §3, §7).
//!
//! `Scene` is the resolved, in-memory form every part of the program works with: every key
//! has its value (a default or the file's). A scene file is read in two steps: `json` reads
//! the text into the typed sections of `file` (serde derive: syntax, unknown keys, the kind
//! of each value), then `validate` checks every value against its rule and fills in the
//! defaults of `defaults`. `material` turns a scene and a volume into the numbered material
//! list of SPEC §3; `window` computes a channel's default display window, `optics` its
//! default scatter and absorption.

pub mod camera;
pub mod change;
pub mod defaults;
pub mod file;
pub mod json;
pub mod material;
pub mod optics;
pub mod validate;
pub mod window;
pub mod write;

pub use camera::{Camera, Ray, ViewGeometry};
pub use change::Change;
use glam::DVec3;
use std::collections::BTreeMap;

/// An absorption coefficient (1/µm per unit density): one value for every `j`, or one per
/// material in material order (SPEC §3).
#[derive(Clone, Debug, PartialEq)]
pub enum Absorb {
    Scalar(f64),
    PerMaterial(Vec<f64>),
}

impl Absorb {
    /// `α_{k,j}` for material `j`.
    pub fn get(&self, j: usize) -> f64 {
        match self {
            Self::Scalar(a) => *a,
            Self::PerMaterial(v) => v[j],
        }
    }
}

/// The look of one material: SPEC §3's `2N + 1` numbers and a colour.
#[derive(Clone, Debug, PartialEq)]
pub struct MaterialStyle {
    /// Emission colour, RGB 0..1.
    pub color: [f64; 3],
    /// Scatter (fluorescence) efficiency η ≥ 0, 1/µm.
    pub scatter: f64,
    /// `α^ex_{k,·}`: how this material absorbs each material's excitation light.
    pub absorb_ex: Absorb,
    /// `α^em_{k,·}`: how this material absorbs each material's emission light.
    pub absorb_em: Absorb,
    /// `false` removes the material entirely but keeps its number.
    pub visible: bool,
}

/// A grey-value channel's display: its window in raw units and its material.
#[derive(Clone, Debug, PartialEq)]
pub struct ChannelStyle {
    /// `[lo, hi]` raw units; `ρ = clamp((v − lo)/(hi − lo), 0, 1)` (SPEC §2).
    pub window: [f64; 2],
    pub material: MaterialStyle,
}

/// The label channel and the materials of its values.
#[derive(Clone, Debug, PartialEq)]
pub struct LabelStyle {
    /// 0-based channel index in the file.
    pub channel: usize,
    /// Label value → material. Values present in the data but not listed here get the
    /// program's default label materials when the material list is built.
    pub materials: BTreeMap<i64, MaterialStyle>,
}

/// Parallel light from infinity (SPEC §3.1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Light {
    /// Unit direction of travel `ℓ`, in the volume frame.
    pub direction: DVec3,
    /// `L0`.
    pub intensity: f64,
}

/// The optional table behind the volume (SPEC §3.5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Table {
    /// Distance in µm from the back face `z = nz·sz/2` (world).
    pub gap_um: f64,
    /// Size as a multiple of the box's x and y extent.
    pub extent: f64,
    pub albedo: [f64; 3],
    /// Mirror reflectance in `[0, 1]`.
    pub mirror: f64,
}

/// The 3D probe, a segment `a → b` of radius `r` (SPEC §3.6). Positions in µm, volume frame
/// (box corner at 0).
#[derive(Clone, Debug, PartialEq)]
pub struct Probe {
    pub a_um: DVec3,
    /// `None` or equal to `a`: a point.
    pub b_um: Option<DVec3>,
    pub radius_um: f64,
    pub material: MaterialStyle,
}

/// The resolved scene (SPEC §7 with every default filled in).
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// One per grey-value channel, in file order, the label channel skipped.
    pub channels: Vec<ChannelStyle>,
    pub labels: Option<LabelStyle>,
    pub light: Light,
    pub camera: Camera,
    pub exposure: f64,
    pub background: [f64; 3],
    pub table: Option<Table>,
    pub probe: Option<Probe>,
}
