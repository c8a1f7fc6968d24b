//! The bundled sample (to be written: issue 2, item 7).

use crate::volume::Volume;

/// The bundled two-channel retina-like sample.
pub fn bundled() -> Volume {
    todo!("bundled sample")
}
