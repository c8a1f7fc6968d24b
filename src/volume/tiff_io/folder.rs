//! A folder of single-plane TIFFs (one file per z slice), opened as one stack.
//!
//! The files are the folder's `*.tif`/`*.tiff` entries (hidden files skipped) in natural sort
//! order (`z2` before `z10`). Each must hold one plane; all must share width, height, samples
//! and sample type. The first file's metadata gives the voxel size.

use super::execute::execute;
use super::plan::{Plan, PlannedPage, plan_file};
use crate::error::LoadError;
use crate::volume::{FileFormat, LoadOptions, Volume};
use std::path::{Path, PathBuf};

/// The TIFF files of a folder in natural sort order.
pub fn list_tiffs(dir: &Path) -> Result<Vec<PathBuf>, LoadError> {
    let mut files: Vec<(String, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let entry = entry?;
        let name = entry.file_name().to_string_lossy().into_owned();
        let lower = name.to_lowercase();
        let is_tiff = lower.ends_with(".tif") || lower.ends_with(".tiff");
        if is_tiff && !name.starts_with('.') && entry.path().is_file() {
            files.push((name, entry.path()));
        }
    }
    files.sort_by(|a, b| natord::compare(&a.0, &b.0));
    Ok(files.into_iter().map(|(_, p)| p).collect())
}

/// Load a folder of single-plane TIFFs as one stack.
pub fn load(dir: &Path, options: &LoadOptions<'_>) -> Result<Volume, LoadError> {
    let paths = list_tiffs(dir)?;
    let Some(first_path) = paths.first() else {
        return Err(LoadError::Malformed(
            "the folder holds no .tif or .tiff files".to_owned(),
        ));
    };
    let budget = options.memory_budget_bytes;
    let (first_file, first_plan) = plan_file(first_path, budget)?;
    let first_pages = single_slice(&first_plan, first_path)?;
    let reference = first_pages[0].page.clone();

    // The whole stack against the budget before planning every file.
    let needed = reference
        .decoded_bytes()
        .saturating_mul(first_pages.len() as u64)
        .saturating_mul(paths.len() as u64);
    if needed > budget {
        return Err(LoadError::TooLarge {
            needed_bytes: needed,
            budget_bytes: budget,
        });
    }

    let mut files = vec![first_file];
    let mut pages: Vec<PlannedPage> = first_pages;
    for (z, path) in paths.iter().enumerate().skip(1) {
        if options.cancel.is_some_and(|c| c.is_cancelled()) {
            return Err(LoadError::Cancelled);
        }
        let (file, plan) = plan_file(path, budget)?;
        let slice = single_slice(&plan, path)?;
        if plan.channels != first_plan.channels || !slice[0].page.same_geometry(&reference) {
            return Err(LoadError::Inconsistent(format!(
                "{} is {} with {} channels, {} is {} with {} channels",
                file_name(path),
                slice[0].page.describe(),
                plan.channels,
                file_name(first_path),
                reference.describe(),
                first_plan.channels
            )));
        }
        files.push(file);
        pages.extend(slice.into_iter().map(|p| at_slice(p, z)));
    }
    let [nx, ny, _] = first_plan.dims;
    let plan = Plan {
        dims: [nx, ny, paths.len()],
        pages,
        format: FileFormat::Folder,
        time_points: 1,
        ..first_plan
    };
    execute(plan, &files, options)
}

/// The pages of a folder file, which must hold one z slice (one page per channel at most).
fn single_slice(plan: &Plan, path: &Path) -> Result<Vec<PlannedPage>, LoadError> {
    if plan.dims[2] != 1 || plan.pages.is_empty() {
        return Err(LoadError::Inconsistent(format!(
            "{} holds {} slices; a folder stack needs one plane per file",
            file_name(path),
            plan.dims[2]
        )));
    }
    Ok(plan.pages.clone())
}

/// A page of file `z` of the folder, placed at slice `z` of the stack.
fn at_slice(page: PlannedPage, z: usize) -> PlannedPage {
    let targets = page
        .targets
        .iter()
        .map(|t| t.map(|(c, _)| (c, z)))
        .collect();
    PlannedPage {
        file: z,
        targets,
        ..page
    }
}

fn file_name(path: &Path) -> String {
    path.file_name().map_or_else(
        || path.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}
