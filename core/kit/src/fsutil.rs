//! File-system helpers: never leave a half-written file, never read more than the memory
//! budget, and know every temporary a run has open (so a signal handler can remove them).

use std::collections::HashSet;
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{LazyLock, Mutex};

/// A temporary path beside `path` (same folder, so the final rename is atomic), unique per
/// process and call: `.NAME.seamflow-PID-N.tmp`.
pub fn temp_beside(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    register(path.with_file_name(format!(".{name}.seamflow-{}.tmp", unique())))
}

/// Like [`temp_beside`] but with `path`'s extension kept last (`.STEM.seamflow-PID-N.tmp.EXT`),
/// for writers that pick the format from the extension.
pub fn temp_beside_keep_ext(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    match path.extension() {
        Some(ext) => register(path.with_file_name(format!(
            ".{stem}.seamflow-{}.tmp.{}",
            unique(),
            ext.to_string_lossy()
        ))),
        None => temp_beside(path),
    }
}

/// `PID-N` with N counting the calls in this process: two writes of one target (parallel
/// batch jobs, a retried stage) never share a temporary.
fn unique() -> String {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    format!("{}-{n}", std::process::id())
}

/// The temporaries made by [`temp_beside`] and not yet renamed or removed.
fn live() -> std::sync::MutexGuard<'static, HashSet<PathBuf>> {
    static LIVE: LazyLock<Mutex<HashSet<PathBuf>>> = LazyLock::new(Default::default);
    // A panic while holding the lock cannot leave the set inconsistent (insert/remove only).
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

fn register(tmp: PathBuf) -> PathBuf {
    live().insert(tmp.clone());
    tmp
}

/// Forget a temporary made by [`temp_beside`] (it was renamed into place or removed).
pub fn forget(tmp: &Path) {
    live().remove(tmp);
}

/// Held while a run moves its outputs into place; [`remove_temporaries`] waits for it, so an
/// interrupted run either commits every output or none.
pub fn commit_lock() -> std::sync::MutexGuard<'static, ()> {
    static COMMIT: Mutex<()> = Mutex::new(());
    COMMIT.lock().unwrap_or_else(|e| e.into_inner())
}

/// Remove every temporary of this process that is still open (for a SIGINT/SIGTERM handler:
/// hold [`commit_lock`] first and exit while holding it). Returns how many were removed.
pub fn remove_temporaries() -> usize {
    remove_temporaries_where(|_| true)
}

fn remove_temporaries_where(select: impl Fn(&Path) -> bool) -> usize {
    let mut set = live();
    let gone: Vec<PathBuf> = set.iter().filter(|p| select(p)).cloned().collect();
    gone.iter()
        .filter(|p| {
            set.remove(*p);
            std::fs::remove_file(p).is_ok()
        })
        .count()
}

/// Rename `from` over `to`, then sync `to`'s folder so the rename itself survives a crash
/// (POSIX makes a rename durable only once the directory is synced).
pub fn rename_durable(from: &Path, to: &Path) -> std::io::Result<()> {
    std::fs::rename(from, to)?;
    forget(from);
    sync_dir(to.parent().unwrap_or(Path::new(".")))
}

/// fsync a folder (a no-op where folders cannot be opened, e.g. Windows).
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    #[cfg(unix)]
    std::fs::File::open(dir)?.sync_all()?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// Read a whole file, refusing one larger than the memory budget ([`crate::budget::limit`]):
/// a regular file by its size before anything is allocated, a stream (a pipe, `/dev/zero`)
/// once it has delivered that much.
pub fn read(path: &Path) -> std::io::Result<Vec<u8>> {
    read_bounded(path, crate::budget::limit())
}

/// [`read`] as UTF-8 text.
pub fn read_to_string(path: &Path) -> std::io::Result<String> {
    read_to_string_bounded(path, crate::budget::limit())
}

/// [`read`] with an explicit limit in bytes.
pub fn read_bounded(path: &Path, limit: u64) -> std::io::Result<Vec<u8>> {
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    let too_big = |what: String| {
        std::io::Error::new(
            std::io::ErrorKind::OutOfMemory,
            crate::budget::OverBudget {
                what,
                need: limit as u128 + 1,
                limit,
            },
        )
    };
    if meta.is_file() && meta.len() > limit {
        return Err(std::io::Error::new(
            std::io::ErrorKind::OutOfMemory,
            crate::budget::OverBudget {
                what: "reading the file".into(),
                need: meta.len() as u128,
                limit,
            },
        ));
    }
    let cap = if meta.is_file() {
        meta.len() as usize
    } else {
        0
    };
    let mut data = Vec::with_capacity(cap);
    file.take(limit.saturating_add(1)).read_to_end(&mut data)?;
    if data.len() as u64 > limit {
        return Err(too_big("reading the stream (it did not end)".into()));
    }
    Ok(data)
}

/// [`read_bounded`] as UTF-8 text.
pub fn read_to_string_bounded(path: &Path, limit: u64) -> std::io::Result<String> {
    String::from_utf8(read_bounded(path, limit)?).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!(
                "not UTF-8 text (invalid byte at offset {})",
                e.utf8_error().valid_up_to()
            ),
        )
    })
}

/// Write `bytes` to `path` via a temporary file and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Write to `path` through `f` on a buffered temporary file, then rename into place; on error
/// the temporary file is removed and `path` is untouched.
pub fn write_atomic_with(
    path: &Path,
    f: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> std::io::Result<()> {
    let tmp = temp_beside(path);
    let result = (|| {
        let file = std::fs::File::create(&tmp)?;
        let mut w = std::io::BufWriter::new(file);
        f(&mut w)?;
        let file = w.into_inner().map_err(|e| e.into_error())?;
        file.sync_all()?;
        rename_durable(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
        forget(&tmp);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_land_whole_and_failed_writes_leave_nothing() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.csv");
        write_atomic(&p, b"x,y,z\n").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"x,y,z\n");
        // a writer that fails half-way: the old file stays, no temporary is left behind
        let e = write_atomic_with(&p, |w| {
            w.write_all(b"partial")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(e.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"x,y,z\n");
        let names: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
        assert_eq!(names.len(), 1, "{names:?}");
    }

    #[test]
    fn reads_are_bounded_by_size_before_allocating_and_streams_by_what_they_deliver() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.ply");
        std::fs::write(&p, vec![b'x'; 1000]).unwrap();
        assert_eq!(read_bounded(&p, 1000).unwrap().len(), 1000);
        let e = read_bounded(&p, 999).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::OutOfMemory);
        assert!(e.to_string().contains("memory budget"), "{e}");
        // an endless stream stops at the limit instead of exhausting memory
        let e = read_bounded(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert!(e.to_string().contains("did not end"), "{e}");
        std::fs::write(&p, b"\xff\xfe").unwrap();
        let e = read_to_string_bounded(&p, 10).unwrap_err().to_string();
        assert!(e.contains("not UTF-8"), "{e}");
    }

    #[test]
    fn live_temporaries_are_tracked_until_renamed_and_removed_on_request() {
        let d = tempfile::tempdir().unwrap();
        let target = d.path().join("seam.csv");
        let a = temp_beside(&target);
        std::fs::write(&a, b"half").unwrap();
        let b = temp_beside(&target);
        std::fs::write(&b, b"whole").unwrap();
        rename_durable(&b, &target).unwrap();
        assert!(live().contains(&a) && !live().contains(&b));
        // (only this test's folder: other tests' temporaries are live too)
        assert_eq!(remove_temporaries_where(|p| p.starts_with(d.path())), 1);
        assert!(!a.exists());
        assert_eq!(std::fs::read(&target).unwrap(), b"whole");
    }

    #[test]
    fn temporaries_are_hidden_unique_and_keep_the_extension_when_asked() {
        let p = Path::new("/x/scan.ply");
        let (a, b) = (temp_beside(p), temp_beside(p));
        assert_ne!(a, b);
        assert_eq!(a.parent(), p.parent());
        assert!(
            a.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with(".scan.ply.")
        );
        let k = temp_beside_keep_ext(p);
        assert_eq!(k.extension().unwrap(), "ply");
        assert!(
            k.file_name()
                .unwrap()
                .to_string_lossy()
                .starts_with(".scan.")
        );
    }
}
