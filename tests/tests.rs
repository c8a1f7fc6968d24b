//! All integration tests, one binary (STYLE habit 10).

// Shared helpers: tiny volumes, temp dirs, the path to ../shared.
mod util;

// The scene file: strict parsing, errors naming their key, the documented defaults.
mod scene;

// The bundled sample: determinism and its known geometry.
mod sample;

// The probe: scan conversion, measurements against the sample's geometry, `sfpview probe`.
mod probe;
