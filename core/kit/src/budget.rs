//! The memory budget: the most bytes one allocation driven by a file (a whole file read, a
//! decompressed block, a merged cloud) may take.
//!
//! A header that declares more than the budget is refused with an error naming the file
//! before anything is allocated, instead of the process aborting when the allocator gives up.
//! The budget is set by [`set_limit`] (the CLI's `--max-memory`), else by the environment
//! variable `SEAMFLOW_MAX_MEMORY` (`8G`, `512M`, bytes), else it is half the machine's
//! physical memory (4 GiB where that cannot be read).

use std::sync::atomic::{AtomicU64, Ordering};

/// The environment variable that sets the budget.
pub const ENV: &str = "SEAMFLOW_MAX_MEMORY";

/// 0 = not set yet.
static LIMIT: AtomicU64 = AtomicU64::new(0);

/// The budget in bytes.
pub fn limit() -> u64 {
    match LIMIT.load(Ordering::Relaxed) {
        0 => {
            let l = std::env::var(ENV)
                .ok()
                .and_then(|v| parse_size(&v).ok())
                .unwrap_or_else(default_limit);
            LIMIT.store(l, Ordering::Relaxed);
            l
        }
        l => l,
    }
}

/// Set the budget (bytes, at least 1).
pub fn set_limit(bytes: u64) {
    LIMIT.store(bytes.max(1), Ordering::Relaxed);
}

/// Half the physical memory (Linux `/proc/meminfo`), or 4 GiB.
fn default_limit() -> u64 {
    std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            let line = s.lines().find(|l| l.starts_with("MemTotal:"))?;
            let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
            Some(kb * 1024 / 2)
        })
        .unwrap_or(4 << 30)
}

/// `4096`, `512K`, `64M`, `8G`, `1T` (binary multiples; a trailing `B`/`iB` is allowed).
pub fn parse_size(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let lower = t.to_ascii_lowercase();
    let body = lower
        .strip_suffix("ib")
        .or_else(|| lower.strip_suffix('b'))
        .unwrap_or(&lower);
    let (num, shift) = match body.chars().last() {
        Some('k') => (&body[..body.len() - 1], 10),
        Some('m') => (&body[..body.len() - 1], 20),
        Some('g') => (&body[..body.len() - 1], 30),
        Some('t') => (&body[..body.len() - 1], 40),
        _ => (body, 0),
    };
    let v: f64 = num
        .trim()
        .parse()
        .map_err(|_| format!("expected a size such as 512M or 8G, found `{t}`"))?;
    let bytes = v * (1u64 << shift) as f64;
    if !(1.0..1.8e19).contains(&bytes) {
        return Err(format!("expected a size of at least 1 byte, found `{t}`"));
    }
    Ok(bytes as u64)
}

/// `bytes` as `3.2 GiB` / `512 MiB` / `40 KiB` / `12 bytes`.
pub fn human(bytes: u128) -> String {
    const UNITS: [(u128, &str); 4] = [
        (1 << 40, "TiB"),
        (1 << 30, "GiB"),
        (1 << 20, "MiB"),
        (1 << 10, "KiB"),
    ];
    for (u, name) in UNITS {
        if bytes >= u {
            return format!("{:.1} {name}", bytes as f64 / u as f64);
        }
    }
    format!("{bytes} bytes")
}

/// `what` needs more memory than the budget allows.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{what} needs {} ({need} bytes), over the memory budget of {} (raise it with --max-memory or {ENV})",
    human(*.need),
    human(*.limit as u128)
)]
pub struct OverBudget {
    pub what: String,
    pub need: u128,
    pub limit: u64,
}

/// Refuse `need` bytes for `what` when over `limit`.
pub fn check_against(
    need: u128,
    limit: u64,
    what: impl FnOnce() -> String,
) -> Result<(), OverBudget> {
    if need > limit as u128 {
        return Err(OverBudget {
            what: what(),
            need,
            limit,
        });
    }
    Ok(())
}

/// Refuse `need` bytes for `what` when over the budget ([`limit`]).
pub fn check(need: u128, what: impl FnOnce() -> String) -> Result<(), OverBudget> {
    check_against(need, limit(), what)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_binary_suffixes() {
        assert_eq!(parse_size("4096").unwrap(), 4096);
        assert_eq!(parse_size("512K").unwrap(), 512 << 10);
        assert_eq!(parse_size("64MiB").unwrap(), 64 << 20);
        assert_eq!(parse_size("1.5g").unwrap(), 3 << 29);
        assert_eq!(parse_size(" 2T ").unwrap(), 2 << 40);
        assert!(parse_size("lots").is_err());
        assert!(parse_size("0").is_err());
        assert!(parse_size("-1G").is_err());
    }

    #[test]
    fn over_the_budget_is_an_error_that_says_how_to_raise_it() {
        assert!(check_against(100, 100, || "x".into()).is_ok());
        let e = check_against(4_294_967_292, 1 << 30, || "scan.pcd: the point data".into())
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("scan.pcd: the point data needs 4.0 GiB"),
            "{e}"
        );
        assert!(e.contains("1.0 GiB") && e.contains("--max-memory"), "{e}");
    }
}
