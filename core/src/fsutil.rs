//! File-system helpers: never leave a half-written file.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// A temporary path beside `path` (same folder, so the final rename is atomic), unique per
/// process and call: `.NAME.seamflow-PID-N.tmp`.
pub fn temp_beside(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.seamflow-{}.tmp", unique()))
}

/// Like [`temp_beside`] but with `path`'s extension kept last (`.STEM.seamflow-PID-N.tmp.EXT`),
/// for writers that pick the format from the extension.
pub fn temp_beside_keep_ext(path: &Path) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    match path.extension() {
        Some(ext) => path.with_file_name(format!(
            ".{stem}.seamflow-{}.tmp.{}",
            unique(),
            ext.to_string_lossy()
        )),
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
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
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
