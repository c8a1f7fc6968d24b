//! All integration tests, one binary (STYLE habit 10).

// Shared helpers: tiny volumes, temp dirs, the path to ../shared.
mod util;

// The TIFF reader and `sfpview info`: generated, hostile, corpus and real files; fuzzing.
mod reader;
