//! One memory budget for the whole program, and fallible allocation.
//!
//! The budget is the smallest of three limits, each of which can end the process when
//! crossed: the memory the system has available (`sysinfo`), the address space this process
//! may still map (RLIMIT_AS less what it maps now: `getrlimit` and `sysinfo`), and what its
//! cgroup still allows (`memory.max` of cgroup v2, `memory.limit_in_bytes` of v1, through
//! `sysinfo`). `--memory-limit SIZE` replaces it ([`set_override`]). Every large allocation
//! is checked against it first ([`check`]) and then made fallibly ([`try_zeroed_vec`],
//! [`try_resize`]), so a failure the estimate missed is an error, not an abort.

use std::sync::atomic::{AtomicU64, Ordering};
use thiserror::Error;

/// The override set by `--memory-limit` (0: none).
static OVERRIDE_BYTES: AtomicU64 = AtomicU64::new(0);

/// Where memory is unknown (no limit can be read): 4 GiB.
const FALLBACK_BYTES: u64 = 4 << 30;

/// Address space kept free for what a budget cannot see: thread stacks, allocator arenas,
/// the program's own smaller buffers.
const ADDRESS_SPACE_RESERVE_BYTES: u64 = 64 << 20;

/// What limits the budget.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Limit {
    /// The memory the system has available.
    Available,
    /// The process's address-space limit (RLIMIT_AS, e.g. `ulimit -v` or `prlimit --as`).
    AddressSpace,
    /// The process's cgroup memory limit (a container, a systemd slice).
    Cgroup,
    /// `--memory-limit`.
    Override,
    /// The memory limit set in the window (Render ▸ Memory limit).
    Window,
    /// Nothing could be read; a fixed 4 GiB.
    Unknown,
}

impl Limit {
    /// How the limit is named in messages.
    pub fn name(self) -> &'static str {
        match self {
            Self::Available => "available memory",
            Self::AddressSpace => "the address-space limit (RLIMIT_AS) of this process",
            Self::Cgroup => "the cgroup memory limit of this process",
            Self::Override => "--memory-limit",
            Self::Window => "the window's memory limit",
            Self::Unknown => "an assumed 4 GiB (the memory could not be read)",
        }
    }
}

/// How many bytes the program may still allocate, and what limits it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Budget {
    pub bytes: u64,
    pub limit: Limit,
}

/// Allocation refused: `what` needs `need_bytes`, the budget allows `budget.bytes` — or,
/// when `by_system`, the budget allowed it and the system refused it all the same (a limit
/// the budget did not see, or memory taken since it was measured).
#[derive(Clone, Debug, Error, PartialEq, Eq)]
#[error("{}", if *by_system {
    refused_message(what, *need_bytes, *budget)
} else {
    needs_message(what, *need_bytes, *budget)
})]
pub struct MemoryError {
    pub what: String,
    pub need_bytes: u64,
    pub budget: Budget,
    pub by_system: bool,
}

/// Replace the budget by `bytes` (`--memory-limit`), or go back to the measured one (`None`).
pub fn set_override(bytes: Option<u64>) {
    OVERRIDE_BYTES.store(bytes.unwrap_or(0), Ordering::Relaxed);
}

/// The budget now: the override, else the smallest of the measured limits.
pub fn budget() -> Budget {
    let o = OVERRIDE_BYTES.load(Ordering::Relaxed);
    if o > 0 {
        return Budget {
            bytes: o,
            limit: Limit::Override,
        };
    }
    measured()
}

/// The smallest of the available memory, the address space left and the cgroup's room.
fn measured() -> Budget {
    use sysinfo::{MemoryRefreshKind, ProcessRefreshKind, ProcessesToUpdate, RefreshKind, System};
    let fallback = Budget {
        bytes: FALLBACK_BYTES,
        limit: Limit::Unknown,
    };
    let refresh = RefreshKind::nothing().with_memory(MemoryRefreshKind::everything());
    let Ok(mut sys) = System::new_with_specifics(refresh) else {
        return fallback;
    };
    let mut best: Option<Budget> = None;
    let mut consider = |bytes: u64, limit: Limit| {
        if best.is_none_or(|b| bytes < b.bytes) {
            best = Some(Budget { bytes, limit });
        }
    };
    let available = sys.available_memory();
    if available > 0 {
        consider(available, Limit::Available);
    }
    if let Some(cg) = sys.cgroup_limits() {
        consider(cg.free_memory, Limit::Cgroup);
    }
    if let Some(limit) = address_space_limit() {
        let pid = sysinfo::get_current_pid().ok();
        let mapped = pid.and_then(|pid| {
            sys.refresh_processes_specifics(
                ProcessesToUpdate::Some(&[pid]),
                false,
                ProcessRefreshKind::nothing().with_memory(),
            );
            sys.process(pid).map(sysinfo::Process::virtual_memory)
        });
        let left = limit
            .saturating_sub(mapped.unwrap_or(0))
            .saturating_sub(ADDRESS_SPACE_RESERVE_BYTES);
        consider(left, Limit::AddressSpace);
    }
    best.unwrap_or(fallback)
}

/// RLIMIT_AS of this process, when it has one.
#[cfg(target_os = "linux")]
fn address_space_limit() -> Option<u64> {
    let mut lim = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit only writes the struct we pass, which lives on our stack.
    #[expect(unsafe_code, reason = "getrlimit has no safe wrapper in std")]
    let rc = unsafe { libc::getrlimit(libc::RLIMIT_AS, &raw mut lim) };
    (rc == 0 && lim.rlim_cur != libc::RLIM_INFINITY).then_some(lim.rlim_cur)
}

#[cfg(not(target_os = "linux"))]
fn address_space_limit() -> Option<u64> {
    None
}

/// Refuse `need_bytes` for `what` ("this stack", "the render model") when over the budget.
pub fn check(need_bytes: u64, what: &str) -> Result<(), MemoryError> {
    check_within(budget(), need_bytes, what)
}

/// [`check`] against a given budget.
pub fn check_within(budget: Budget, need_bytes: u64, what: &str) -> Result<(), MemoryError> {
    if need_bytes <= budget.bytes {
        return Ok(());
    }
    Err(MemoryError {
        what: what.to_owned(),
        need_bytes,
        budget,
        by_system: false,
    })
}

/// "this stack needs 1.4 GB; 0.9 GB is available (…); try …".
pub fn needs_message(what: &str, need_bytes: u64, budget: Budget) -> String {
    let hint = match budget.limit {
        Limit::Override => "raise --memory-limit, or use a smaller stack",
        Limit::Window => {
            "raise the memory limit (side panel, Render), crop the stack, or raise the light reduction"
        }
        _ => {
            "free memory, use a smaller stack, or --memory-limit SIZE if more is free than measured"
        }
    };
    format!(
        "{what} needs {}; {} is available (the budget: {}); {hint}",
        format_bytes(need_bytes),
        format_bytes(budget.bytes),
        budget.limit.name()
    )
}

/// "… needs 1.4 GB; the system refused it although the budget (…) allowed it; …".
pub fn refused_message(what: &str, need_bytes: u64, budget: Budget) -> String {
    let hint = match budget.limit {
        Limit::Override => "lower --memory-limit to what this process can really get",
        Limit::Window => "lower the memory limit (side panel, Render), or crop the stack",
        _ => "free memory, or use a smaller stack",
    };
    format!(
        "{what} needs {}; the system refused it although the budget ({}, {}) allowed it; {hint}",
        format_bytes(need_bytes),
        format_bytes(budget.bytes),
        budget.limit.name()
    )
}

/// A zeroed vector of `n` elements, or an error instead of an abort when the memory is not
/// there. Large ones come fresh from the system (calloc), so untouched pages cost nothing.
pub fn try_zeroed_vec<T: bytemuck::Zeroable>(n: usize, what: &str) -> Result<Vec<T>, MemoryError> {
    bytemuck::allocation::try_zeroed_vec(n).map_err(|()| refused(what, n, size_of::<T>()))
}

/// `n` copies of `value`, or an error instead of an abort when the memory is not there.
pub fn try_filled<T: Clone>(n: usize, value: T, what: &str) -> Result<Vec<T>, MemoryError> {
    let mut v = try_empty(n, what)?;
    v.resize(n, value);
    Ok(v)
}

/// The `n` values `f` makes, in order, or an error instead of an abort when the memory
/// is not there (the vector is reserved whole before `f` runs).
pub fn try_vec_with<T>(
    n: usize,
    what: &str,
    mut f: impl FnMut(usize) -> T,
) -> Result<Vec<T>, MemoryError> {
    let mut v = try_empty(n, what)?;
    v.extend((0..n).map(&mut f));
    Ok(v)
}

/// The values of `iter` (at most `n` of them), reserved whole first: a collect that
/// fails with an error instead of an abort.
pub fn try_collect<T>(
    n: usize,
    iter: impl IntoIterator<Item = T>,
    what: &str,
) -> Result<Vec<T>, MemoryError> {
    let mut v = try_empty(n, what)?;
    v.extend(iter.into_iter().take(n));
    Ok(v)
}

/// An empty vector with room for `n` values.
fn try_empty<T>(n: usize, what: &str) -> Result<Vec<T>, MemoryError> {
    let mut v = Vec::new();
    v.try_reserve_exact(n)
        .map_err(|_| refused(what, n, size_of::<T>()))?;
    Ok(v)
}

/// Resize `buf` to `len` bytes (new bytes 0), failing instead of aborting.
pub fn try_resize(buf: &mut Vec<u8>, len: usize, what: &str) -> Result<(), MemoryError> {
    if len > buf.len() {
        buf.try_reserve_exact(len - buf.len())
            .map_err(|_| refused(what, len, 1))?;
    }
    buf.resize(len, 0);
    Ok(())
}

/// The error of an allocation the system refused.
fn refused(what: &str, n: usize, size: usize) -> MemoryError {
    MemoryError {
        what: what.to_owned(),
        need_bytes: (n as u64).saturating_mul(size as u64),
        budget: budget(),
        by_system: true,
    }
}

/// Bytes for people: "512 B", "1.4 GB", "10.0 GB" (decimal units).
pub fn format_bytes(bytes: u64) -> String {
    const UNITS: [(&str, f64); 4] = [("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)];
    let b = bytes as f64;
    for (unit, size) in UNITS {
        if b >= size {
            return format!("{:.1} {unit}", b / size);
        }
    }
    format!("{bytes} B")
}

/// Parse a size such as `512M`, `2G`, `1.5GiB`, `800000000` (K, M, G, T are binary, 1024ⁿ,
/// with or without `iB`/`B`; a bare number is bytes).
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t
        .find(|c: char| !(c.is_ascii_digit() || c == '.'))
        .unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let value: f64 = number
        .parse()
        .map_err(|_| format!("`{text}` is not a size (try 512M or 2G)"))?;
    let shift = match unit.trim().to_ascii_uppercase().as_str() {
        "" | "B" => 0,
        "K" | "KB" | "KIB" => 10,
        "M" | "MB" | "MIB" => 20,
        "G" | "GB" | "GIB" => 30,
        "T" | "TB" | "TIB" => 40,
        _ => return Err(format!("`{text}`: unknown unit (use K, M, G or T)")),
    };
    let bytes = value * (1u64 << shift) as f64;
    if !bytes.is_finite() || bytes < 1.0 || bytes > u64::MAX as f64 {
        return Err(format!("`{text}` is not a usable memory limit"));
    }
    Ok(bytes as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_impossible_allocation_is_an_error_not_an_abort() {
        let n = usize::MAX / 16;
        let e = try_filled(n, 0u64, "a test buffer").unwrap_err();
        assert_eq!(e.what, "a test buffer");
        assert_eq!(e.need_bytes, (n as u64).saturating_mul(8));
        assert!(e.by_system);
        assert!(e.to_string().starts_with("a test buffer needs "), "{e}");
        assert!(e.to_string().contains("the system refused it"), "{e}");
        assert!(try_vec_with(n, "a test buffer", |i| i as u32).is_err());
        assert!(try_collect(n, 0..n, "a test buffer").is_err());
        assert!(try_zeroed_vec::<u32>(n, "a test buffer").is_err());
        // And what fits is what was asked.
        assert_eq!(try_filled(3, 7u8, "x").unwrap(), vec![7, 7, 7]);
        assert_eq!(try_vec_with(3, "x", |i| i * 2).unwrap(), vec![0, 2, 4]);
        assert_eq!(try_collect(2, [5, 6, 7], "x").unwrap(), vec![5, 6]);
    }

    #[test]
    fn sizes_parse() {
        assert_eq!(parse_size("512M"), Ok(512 << 20));
        assert_eq!(parse_size("2G"), Ok(2 << 30));
        assert_eq!(parse_size("1.5GiB"), Ok(3 << 29));
        assert_eq!(parse_size("800"), Ok(800));
        assert!(parse_size("lots").is_err());
        assert!(parse_size("2X").is_err());
        assert!(parse_size("0").is_err());
    }

    #[test]
    fn the_budget_is_positive_and_the_override_wins() {
        assert!(measured().bytes > 0);
        let over = Budget {
            bytes: 2 << 20,
            limit: Limit::Override,
        };
        assert!(check_within(over, 2 << 20, "this stack").is_ok());
        let e = check_within(over, 3 << 20, "this stack").expect_err("over the override");
        let text = e.to_string();
        assert!(
            text.starts_with(
                "this stack needs 3.1 MB; 2.1 MB is available (the budget: --memory-limit)"
            ),
            "{text}"
        );
        assert_eq!(format_bytes(1_400_000_000), "1.4 GB");
    }

    #[test]
    fn fallible_allocation_reports_instead_of_aborting() {
        let v: Vec<u16> = try_zeroed_vec(1000, "test").expect("small");
        assert_eq!(v.len(), 1000);
        assert!(try_zeroed_vec::<u64>(usize::MAX / 4, "huge").is_err());
        let mut b = Vec::new();
        try_resize(&mut b, 10, "buf").expect("small");
        assert_eq!(b, vec![0; 10]);
    }
}
