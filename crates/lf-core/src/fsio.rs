//! Atomic file output: write beside the destination, then rename, so that an
//! interrupted run never leaves something that looks complete.

use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::CoreError;

fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn write_err(path: &Path, e: impl std::fmt::Display) -> CoreError {
    CoreError::Write {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// Writes `path` atomically: `fill` writes into a temporary file in the same
/// directory, which is flushed, synced and renamed over `path` only if `fill`
/// succeeds. On any error the temporary file is removed and an existing
/// `path` is left untouched.
pub fn write_atomic<F>(path: &Path, fill: F) -> Result<(), CoreError>
where
    F: FnOnce(&mut BufWriter<&mut std::fs::File>) -> Result<(), String>,
{
    let dir = parent_dir(path);
    let mut builder = tempfile::Builder::new();
    builder.prefix(".lf-partial-");
    // Outputs get the usual permissions (0666 less the umask), not the
    // owner-only ones temporary files are created with.
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    let mut tmp = builder.tempfile_in(&dir).map_err(|e| {
        write_err(
            path,
            format!("cannot create a temporary file in {}: {e}", dir.display()),
        )
    })?;
    {
        let mut w = BufWriter::new(tmp.as_file_mut());
        fill(&mut w).map_err(|e| write_err(path, e))?;
        w.flush().map_err(|e| write_err(path, e))?;
    }
    tmp.as_file().sync_all().map_err(|e| write_err(path, e))?;
    tmp.persist(path).map_err(|e| write_err(path, e.error))?;
    Ok(())
}

/// Writes a whole directory atomically: `fill` populates a temporary
/// directory beside `path`; on success an existing `path` is moved aside, the
/// new directory renamed into place and the old one removed. On error the
/// temporary directory is removed and `path` is untouched.
pub fn write_dir_atomic<F>(path: &Path, fill: F) -> Result<(), CoreError>
where
    F: FnOnce(&Path) -> Result<(), CoreError>,
{
    let dir = parent_dir(path);
    if path.exists() && !path.is_dir() {
        return Err(write_err(
            path,
            "exists and is not a directory; remove it or choose another name",
        ));
    }
    let mut builder = tempfile::Builder::new();
    builder.prefix(".lf-partial-");
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o777));
    let tmp = builder.tempdir_in(&dir).map_err(|e| {
        write_err(
            path,
            format!("cannot create a temporary directory in {}: {e}", dir.display()),
        )
    })?;
    fill(tmp.path())?;
    let tmp_path = tmp.keep();
    let old = if path.exists() {
        let aside = dir.join(format!(".lf-old-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&aside);
        std::fs::rename(path, &aside).map_err(|e| write_err(path, e))?;
        Some(aside)
    } else {
        None
    };
    if let Err(e) = std::fs::rename(&tmp_path, path) {
        if let Some(aside) = &old {
            let _ = std::fs::rename(aside, path);
        }
        let _ = std::fs::remove_dir_all(&tmp_path);
        return Err(write_err(path, e));
    }
    if let Some(aside) = old {
        let _ = std::fs::remove_dir_all(aside);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn failed_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.txt");
        write_atomic(&p, |w| w.write_all(b"old").map_err(|e| e.to_string())).unwrap();
        let e = write_atomic(&p, |w| {
            w.write_all(b"half").map_err(|e| e.to_string())?;
            Err("disk full".into())
        });
        assert!(e.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(leftovers, 1, "temporary file left behind");
    }

    #[cfg(unix)]
    #[test]
    fn outputs_get_ordinary_permissions() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let (f, d) = (dir.path().join("f"), dir.path().join("d"));
        write_atomic(&f, |w| w.write_all(b"x").map_err(|e| e.to_string())).unwrap();
        write_dir_atomic(&d, |_| Ok(())).unwrap();
        // The same modes as a file and a directory created plainly (0666
        // and 0777 less the umask).
        let mode = |p: &Path| std::fs::metadata(p).unwrap().permissions().mode() & 0o777;
        let (pf, pd) = (dir.path().join("plain-f"), dir.path().join("plain-d"));
        std::fs::File::create(&pf).unwrap();
        std::fs::create_dir(&pd).unwrap();
        assert_eq!(mode(&f), mode(&pf));
        assert_eq!(mode(&d), mode(&pd));
    }

    #[test]
    fn directory_is_replaced_whole_or_not_at_all() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("lf");
        write_dir_atomic(&p, |d| std::fs::write(d.join("a"), b"1").map_err(|e| write_err(d, e))).unwrap();
        let e = write_dir_atomic(&p, |d| {
            std::fs::write(d.join("b"), b"2").unwrap();
            Err(write_err(d, "interrupted"))
        });
        assert!(e.is_err());
        assert!(p.join("a").exists() && !p.join("b").exists());
        write_dir_atomic(&p, |d| std::fs::write(d.join("c"), b"3").map_err(|e| write_err(d, e))).unwrap();
        assert!(!p.join("a").exists() && p.join("c").exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }
}
