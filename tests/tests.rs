//! All integration tests, one binary (STYLE habit 10).

// Shared helpers: tiny volumes, temp dirs, the path to ../shared.
mod util;

// Successive adaptive refinement with synthetic tracers (issue 4).
mod progressive;
