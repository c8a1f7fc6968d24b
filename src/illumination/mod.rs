//! The illumination phase (SPEC §3.1): light fields by template rays, back sampling, layer
//! interpolation or none.

/// How light fields are computed (`--illum`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum IllumMethod {
    /// Template rays from the base plane on the principal face (the paper's method).
    #[default]
    Template,
    /// Each layer bilinearly from the previous one (Ebert & Parent); kept to show its blur.
    Layer,
    /// Back sampling towards the light from every light-field point: exact, O(n⁴).
    Back,
    /// `L ≡ L0`.
    None,
}

pub mod lattice;
pub mod layer;
pub mod template;
