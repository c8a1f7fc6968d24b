//! The viewing phase (SPEC §3.3), driven from the screen: any set of pixels.

/// Sampling along view rays (`--interp`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Interp {
    /// Template samples, no interpolation.
    Template,
    /// Nearest neighbour: the template bends when the accumulated difference passes ½.
    Nearest,
    /// Samples on voxel-centre planes perpendicular to the principal axis, bilinear in-plane.
    #[default]
    Bilinear,
    /// Trilinear samples by DDA, one-voxel steps.
    Trilinear,
    /// Trilinear samples every `0.1·min(s)` µm (SPEC §5).
    Reference,
}
