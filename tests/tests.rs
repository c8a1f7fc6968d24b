//! All integration tests, one binary (STYLE habit 10).

// Shared helpers: tiny volumes, temp dirs, the path to ../shared.
mod util;

// Light fields: template rays, layer interpolation, selective re-illumination.
mod illumination;
