//! All integration tests, one binary (STYLE habit 10).

// Shared helpers: synthetic volumes, scenes and renderers; the path to ../shared.
mod util;

// Closed forms of the SFP model on synthetic volumes (slabs, chords, table, mirror).
mod analytic;

// The renderer's framework: light-field counts, trilinear vs reference, pixel subsets,
// edits, the screen mask, and `sfpview render`.
mod render;

// The reference where absorption is strong: closed forms, an independent per-point integral.
mod reference;

// Selective re-illumination through the renderer: probe moves exact and cheap.
mod selective;

// Successive adaptive refinement with synthetic tracers (issue 4).
mod progressive;

// The refiner on the real renderer: the four interactions, `render --progressive`,
// `bench refine` (issue 4).
mod progressive_render;
// The scene file: strict parsing, errors naming their key, the documented defaults.
mod scene;

// The bundled sample: determinism and its known geometry.
mod sample;

// The probe: scan conversion, measurements against the sample's geometry, `sfpview probe`.
mod probe;

// `sfpview bench charts`: every CSV's columns and sweeps, the charts, Table 1.
mod charts;

// Viewing modes against `reference` (Eq. 1 budgets, quality order), pixel subsets per mode.
mod interp;
// The TIFF reader and `sfpview info`: generated, hostile, corpus and real files; fuzzing.
mod reader;

// Light fields: template rays, layer interpolation, selective re-illumination.
mod illumination;

// Model no more than the scene needs: unabsorbed fields, window edits, crops (counters).
mod model_needs;

// Density windowing against closed forms: inside the window, above hi, NaN, a ramp.
mod windowed;

// Stability where each method fails: ripples, zoom, degenerate views, layer blur, extremes.
mod stability;

// The default look on the real stacks and the sample: no channel hidden, bright, labels in
// distinct colours, the box filling the view (issue 11 part 6).
mod looks;

// The GUI, headless with egui_kittest: sample on screen, widgets to edits, errors, probe, drags.
mod gui;
