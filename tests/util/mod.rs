//! Helpers shared by the integration tests.
#![allow(dead_code)]

use sfpview::volume::{LoadOptions, Volume};
use std::path::PathBuf;

pub mod measure;
pub mod synthetic;

/// `../shared` beside the repository (or `$SFPVIEW_SHARED_DIR`, for a checkout elsewhere),
/// when present.
pub fn shared_dir() -> Option<PathBuf> {
    let p = std::env::var_os("SFPVIEW_SHARED_DIR").map_or_else(
        || PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared"),
        PathBuf::from,
    );
    p.is_dir().then_some(p)
}

/// `../shared` for a test that checks `what` there. When it is absent the test passes with
/// nothing checked (saying so) — unless `SFPVIEW_REQUIRE_SHARED=1` (as CI sets it), where
/// the absence fails the test.
pub fn require_shared(what: &str) -> Option<PathBuf> {
    let dir = shared_dir();
    if dir.is_none() {
        assert!(
            std::env::var("SFPVIEW_REQUIRE_SHARED").as_deref() != Ok("1"),
            "SFPVIEW_REQUIRE_SHARED=1 but ../shared is absent: {what} cannot be checked"
        );
        println!("skipped: ../shared is absent, {what} not checked");
    }
    dir
}

/// The file `rel` under `../shared` (e.g. `data/x.tif`), like [`require_shared`]: absent, the
/// test passes with nothing checked, unless `SFPVIEW_REQUIRE_SHARED=1`.
pub fn require_shared_file(rel: &str) -> Option<PathBuf> {
    let path = require_shared(rel)?.join(rel);
    if !path.exists() {
        assert!(
            std::env::var("SFPVIEW_REQUIRE_SHARED").as_deref() != Ok("1"),
            "SFPVIEW_REQUIRE_SHARED=1 but ../shared/{rel} is absent"
        );
        println!("skipped: ../shared/{rel} is absent");
        return None;
    }
    Some(path)
}

/// The stack `name` of `../shared/data`, loaded, like [`require_shared_file`]: `None` (saying
/// why) when it is absent, unless `SFPVIEW_REQUIRE_SHARED=1`.
pub fn shared_stack(name: &str) -> Option<Volume> {
    let path = require_shared_file(&format!("data/{name}"))?;
    let options = LoadOptions {
        memory_budget_bytes: 1 << 30,
        time_point: 0,
        progress: None,
        cancel: None,
    };
    Some(sfpview::volume::load(&path, &options).unwrap_or_else(|e| panic!("{name}: {e}")))
}
