//! Stability where each method fails (issue 12 §3), each asserting figures: ripples on a
//! strongly absorbing cube, high zoom, degenerate views and lights, layer blur, extremes.

// The paper's Fig. 3: ripples on the lit faces of an absorbing cube, falling with ρ.
mod ripples;

// The paper's Fig. 8: template and nearest at zoom 8 and 16 against bilinear.
mod zoom;

// Axis, diagonal and grazing views and lights: no NaN, no missing ray, no seam.
mod views;

// A plate's shadow edge: blurred by layer interpolation, sharp with template rays and back.
mod layer_blur;

// Extremes: one slice, a 1×1×N column, 10:1 voxels, zoom 0.05 and 50, opaque and
// transparent materials, exposure 0, a zero-range window, NaN and ±Inf in float data.
mod extremes;
