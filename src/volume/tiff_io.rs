//! TIFF decoding (to be written: issue 2).

use super::{LoadOptions, Volume};
use crate::error::LoadError;

/// Load a TIFF file or a folder of TIFFs.
pub fn load(_path: &std::path::Path, _options: &LoadOptions<'_>) -> Result<Volume, LoadError> {
    Err(LoadError::Unsupported(
        "the TIFF reader is not written yet".to_owned(),
    ))
}
