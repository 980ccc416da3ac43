//! Safe file input and output: the one place that decides what may be read
//! and what may be replaced.
//!
//! * **Inputs** are opened by [`open_input`] / [`read_input`]: regular files
//!   only (a FIFO, device, socket or directory is refused by its type before
//!   it is opened, so nothing blocks or streams forever) and read with an
//!   explicit byte limit (never the metadata length, which is 0 for devices).
//! * **Outputs** are described by an [`Output`], made by [`Output::prepare`]
//!   before any work: its directory must exist and be writable; an existing
//!   file or directory there is replaced only if it is a previous output of
//!   the same [`OutputKind`] (recognised by its magic bytes or manifest), or
//!   with `force`; and it may never be, contain, or lie inside one of the
//!   command's inputs (not even with `force`).
//! * **Writes** go to a temporary beside the destination (named
//!   `.lf-partial-<name>.<pid>.<random>`) that is renamed into place only when
//!   complete; an interrupted run leaves no final name. Temporaries of the
//!   running process are listed so that [`remove_temporaries`] (called by the
//!   binaries' SIGINT/SIGTERM handler) can delete them, and the next write to
//!   the same destination removes those left by a process that no longer
//!   exists (a `kill -9`, a power cut).

use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::CoreError;

/// Prefix of every temporary file or directory the project writes.
pub const PARTIAL_PREFIX: &str = ".lf-partial-";
/// Prefix of a previous output moved aside while its replacement is renamed
/// into place.
pub const OLD_PREFIX: &str = ".lf-old-";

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

fn read_err(path: &Path, e: impl std::fmt::Display) -> CoreError {
    CoreError::Read {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The name of a file type, for messages.
fn type_name(ft: std::fs::FileType) -> &'static str {
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() {
            return "a FIFO (named pipe)";
        }
        if ft.is_char_device() {
            return "a character device";
        }
        if ft.is_block_device() {
            return "a block device";
        }
        if ft.is_socket() {
            return "a socket";
        }
    }
    if ft.is_dir() {
        "a directory"
    } else if ft.is_symlink() {
        "a symbolic link"
    } else if ft.is_file() {
        "a regular file"
    } else {
        "not a regular file"
    }
}

// ---------------------------------------------------------------- inputs --

/// Opens `path` for reading if it is a regular file (after following
/// symbolic links); `what` names it in errors ("camera file", "scene").
/// Devices, FIFOs, sockets and directories are refused by type before they
/// are opened, and the open itself does not block.
pub fn open_input(path: &Path, what: &str) -> Result<std::fs::File, CoreError> {
    let meta = std::fs::metadata(path).map_err(|e| read_err(path, io_text(&e)))?;
    if !meta.is_file() {
        return Err(read_err(
            path,
            format!("the {what} is {}, not a regular file", type_name(meta.file_type())),
        ));
    }
    let mut opts = std::fs::OpenOptions::new();
    opts.read(true);
    #[cfg(unix)]
    {
        use std::os::unix::fs::OpenOptionsExt;
        // Had the file been swapped for a FIFO since the check, the open
        // must not wait for a writer.
        opts.custom_flags(libc::O_NONBLOCK);
    }
    let f = opts.open(path).map_err(|e| read_err(path, io_text(&e)))?;
    let meta = f.metadata().map_err(|e| read_err(path, io_text(&e)))?;
    if !meta.is_file() {
        return Err(read_err(
            path,
            format!("the {what} is {}, not a regular file", type_name(meta.file_type())),
        ));
    }
    Ok(f)
}

/// Reads a whole regular file of at most `limit` bytes ([`open_input`]'s
/// checks first); a longer one is refused without reading past the limit.
pub fn read_input(path: &Path, limit: u64, what: &str) -> Result<Vec<u8>, CoreError> {
    let f = open_input(path, what)?;
    let mut bytes = Vec::new();
    f.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| read_err(path, io_text(&e)))?;
    if bytes.len() as u64 > limit {
        return Err(read_err(
            path,
            format!(
                "the {what} is larger than {}, more than any valid one",
                crate::human_bytes(limit)
            ),
        ));
    }
    Ok(bytes)
}

/// [`read_input`] for UTF-8 text.
pub fn read_input_text(path: &Path, limit: u64, what: &str) -> Result<String, CoreError> {
    String::from_utf8(read_input(path, limit, what)?).map_err(|e| {
        read_err(
            path,
            format!("the {what} is not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// The message of an I/O error without Rust's `(os error N)` suffix.
pub fn io_text(e: &std::io::Error) -> String {
    let s = e.to_string();
    match s.find(" (os error") {
        Some(i) => s[..i].to_string(),
        None => s,
    }
}

// --------------------------------------------------------------- outputs --

/// A kind of output: what [`Output::prepare`] may replace without `force`.
#[derive(Debug, Clone, Copy)]
pub struct OutputKind {
    /// What it is, for messages ("light-field directory", "PNG or EXR image").
    pub what: &'static str,
    /// Whether it is a directory (else a file).
    pub dir: bool,
    /// Whether an existing file or directory is a previous output of this
    /// kind (checked by magic bytes or manifest; never trusts the name alone).
    pub recognise: fn(&Path) -> bool,
}

/// Whether the file starts with one of `magics` (read through
/// [`open_input`], so a device or FIFO never matches).
pub fn starts_with_magic(path: &Path, magics: &[&[u8]]) -> bool {
    let Ok(f) = open_input(path, "file") else { return false };
    let mut head = Vec::new();
    let longest = magics.iter().map(|m| m.len()).max().unwrap_or(0) as u64;
    if f.take(longest).read_to_end(&mut head).is_err() {
        return false;
    }
    magics.iter().any(|m| head.starts_with(m))
}

fn is_image(path: &Path) -> bool {
    starts_with_magic(path, &[b"\x89PNG\r\n\x1a\n", &[0x76, 0x2f, 0x31, 0x01]])
}

/// Whether every entry of `dir` is a plain file whose name `own` accepts
/// (a directory of only our own files). Temporaries of ours count as own.
pub fn dir_holds_only(dir: &Path, own: fn(&str) -> bool) -> bool {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return false;
    };
    for e in entries {
        let Ok(e) = e else { return false };
        let name = e.file_name();
        let Some(name) = name.to_str() else { return false };
        if name.starts_with(PARTIAL_PREFIX) {
            continue;
        }
        let plain = e.file_type().map(|t| t.is_file()).unwrap_or(false);
        if !plain || !own(name) {
            return false;
        }
    }
    true
}

fn numbered(name: &str, prefix: &str, exts: &[&str]) -> bool {
    let Some(rest) = name.strip_prefix(prefix) else {
        return false;
    };
    let Some((digits, ext)) = rest.split_once('.') else {
        return false;
    };
    !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) && exts.contains(&ext)
}

/// An image written by [`crate::Film::write`]: a PNG or an EXR file.
pub const IMAGE: OutputKind = OutputKind {
    what: "PNG or EXR image",
    dir: false,
    recognise: is_image,
};

/// A camera-path frame directory ([`crate::render_path`]).
pub const FRAMES: OutputKind = OutputKind {
    what: "frame directory (frame-NNNNN.png, preview.gif)",
    dir: true,
    recognise: |d| dir_holds_only(d, |n| n == crate::PREVIEW_FILE || numbered(n, "frame-", &["png"])),
};

/// A focal-stack directory ([`crate::render_focal_stack`]).
pub const FOCAL_STACK: OutputKind = OutputKind {
    what: "focal-stack directory (focus-NNN images, stack.json)",
    dir: true,
    recognise: |d| dir_holds_only(d, |n| n == crate::STACK_INDEX || numbered(n, "focus-", &["png", "exr"])),
};

/// A file inside a directory being written (a manifest, an index): the
/// directory is new, so nothing is ever replaced.
pub const PART: OutputKind = OutputKind {
    what: "new file",
    dir: false,
    recognise: |_| false,
};

/// A camera file (JSON with an `eye`), as the walk viewer saves them.
pub const CAMERA_FILE: OutputKind = OutputKind {
    what: "camera file",
    dir: false,
    recognise: |p| {
        read_input(p, 1 << 16, "camera file")
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .is_some_and(|v| v.get("eye").is_some())
    },
};

/// A destination checked for writing: made by [`Output::prepare`] (or
/// [`Output::new`]) and taken by every function that writes a file or
/// directory, which re-checks it at the moment of replacing.
#[derive(Debug, Clone)]
pub struct Output {
    path: PathBuf,
    kind: OutputKind,
    force: bool,
}

/// `path` made absolute and free of `..` and links, as far as it exists.
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = std::fs::canonicalize(path) {
        return Some(p);
    }
    let name = path.file_name()?;
    Some(std::fs::canonicalize(parent_dir(path)).ok()?.join(name))
}

impl Output {
    /// Checks `path` as a destination of `kind`, before any work:
    ///
    /// * its directory exists and a file can be created there;
    /// * it is not a symbolic link, device, FIFO or socket, and not a
    ///   directory where a file belongs or the other way round;
    /// * if it exists, it is empty or a previous output of this kind,
    ///   unless `force`;
    /// * it is not one of `inputs`, does not lie inside one, and does not
    ///   contain one — refused even with `force`.
    pub fn prepare(path: &Path, kind: OutputKind, inputs: &[&Path], force: bool) -> Result<Output, CoreError> {
        let out = Output {
            path: path.to_path_buf(),
            kind,
            force,
        };
        out.check_inputs(inputs)?;
        out.check_existing()?;
        let dir = parent_dir(path);
        match std::fs::metadata(&dir) {
            Ok(m) if m.is_dir() => {}
            Ok(_) => return Err(write_err(path, format!("{} is not a directory", dir.display()))),
            Err(_) => return Err(write_err(path, format!("directory {} does not exist", dir.display()))),
        }
        tempfile::Builder::new()
            .prefix(&partial_prefixes(path).1)
            .tempfile_in(&dir)
            .map_err(|e| {
                write_err(
                    path,
                    format!("cannot create files in {}: {}", dir.display(), io_text(&e)),
                )
            })?;
        Ok(out)
    }

    /// A destination of `kind` with no inputs to protect and no `force`: the
    /// replacement rule alone (for files inside a directory being written,
    /// and for library users writing a fresh name).
    pub fn new(path: &Path, kind: OutputKind) -> Result<Output, CoreError> {
        let out = Output {
            path: path.to_path_buf(),
            kind,
            force: false,
        };
        out.check_existing()?;
        Ok(out)
    }

    /// The destination path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether an existing output of another kind may be replaced.
    pub fn force(&self) -> bool {
        self.force
    }

    /// Refuses `inputs` that equal, contain or lie inside this output (for
    /// inputs only known after loading, such as a scene's MTL files).
    pub fn check_inputs(&self, inputs: &[&Path]) -> Result<(), CoreError> {
        let Some(out) = resolved(&self.path) else { return Ok(()) };
        for input in inputs {
            let Some(inp) = resolved(input) else { continue };
            let clash = if inp == out {
                "it is also an input"
            } else if inp.starts_with(&out) {
                "it contains the input"
            } else if out.starts_with(&inp) {
                "it lies inside the input"
            } else {
                continue;
            };
            return Err(write_err(
                &self.path,
                format!(
                    "{clash} {}, which is never replaced; choose another output",
                    input.display()
                ),
            ));
        }
        Ok(())
    }

    /// Refuses two outputs of one command that are the same file or
    /// directory, or one inside the other.
    pub fn check_distinct(&self, other: &Output) -> Result<(), CoreError> {
        let (Some(a), Some(b)) = (resolved(&self.path), resolved(&other.path)) else {
            return Ok(());
        };
        if a == b || a.starts_with(&b) || b.starts_with(&a) {
            return Err(write_err(
                &self.path,
                format!(
                    "it is also the output {}; give two different outputs",
                    other.path.display()
                ),
            ));
        }
        Ok(())
    }

    /// The replacement rule for what exists at the path now.
    fn check_existing(&self) -> Result<(), CoreError> {
        let path = &self.path;
        let Ok(meta) = std::fs::symlink_metadata(path) else {
            return Ok(());
        };
        let ft = meta.file_type();
        let kind = &self.kind;
        if ft.is_symlink() {
            return Err(write_err(
                path,
                "it is a symbolic link; give the real path, or remove the link",
            ));
        }
        let right_type = if kind.dir { ft.is_dir() } else { ft.is_file() };
        if !right_type {
            return Err(write_err(
                path,
                format!(
                    "it is {}, where a {} belongs; choose another name",
                    type_name(ft),
                    kind.what
                ),
            ));
        }
        let empty = if kind.dir {
            std::fs::read_dir(path).map(|mut d| d.next().is_none()).unwrap_or(false)
        } else {
            meta.len() == 0
        };
        if self.force || empty || (kind.recognise)(path) {
            return Ok(());
        }
        Err(write_err(
            path,
            format!(
                "it exists and is not a {}, so it is not replaced; choose another name, or give --force to replace it",
                kind.what
            ),
        ))
    }
}

// ------------------------------------------- temporaries and interruption --

/// Temporaries this process has created and not yet renamed into place.
static LIVE: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn live() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

fn unregister(list: &mut Vec<PathBuf>, p: &Path) {
    list.retain(|x| x != p);
}

fn remove_any(p: &Path) {
    for _ in 0..3 {
        let r = match std::fs::symlink_metadata(p) {
            Ok(m) if m.is_dir() => std::fs::remove_dir_all(p),
            Ok(_) => std::fs::remove_file(p),
            Err(_) => return,
        };
        if r.is_ok() {
            return;
        }
    }
}

/// Deletes every temporary this process has not yet renamed into place, and
/// keeps it from finishing any further write. For a signal handler (the
/// binaries install one for SIGINT, SIGTERM and SIGHUP) or a fatal error:
/// a write in progress is either already complete under its final name or
/// leaves nothing. Holds the registry until the process exits, so call it
/// only on the way out.
pub fn remove_temporaries() {
    let mut list = live();
    for p in list.iter().rev() {
        remove_any(p);
    }
    list.clear();
    std::mem::forget(list);
}

/// The naming of this process's temporaries for `path`: the prefix shared
/// by every process writing there, and this process's own.
fn partial_prefixes(path: &Path) -> (String, String) {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut end = name.len().min(96);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    let shared = format!("{PARTIAL_PREFIX}{}.", &name[..end]);
    let own = format!("{shared}{}.", std::process::id());
    (shared, own)
}

#[cfg(unix)]
fn process_alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks that the process exists.
    let r = unsafe { libc::kill(pid as libc::pid_t, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

#[cfg(not(unix))]
fn process_alive(_pid: u32) -> bool {
    true
}

/// Removes the temporaries for `path` left by processes that have ended,
/// and puts back a previous output that such a process had moved aside but
/// not yet replaced. Nothing to do inside a directory that is itself one of
/// our temporaries (the files of an output being written).
pub fn remove_stale(path: &Path) {
    let dir = parent_dir(path);
    if dir
        .file_name()
        .is_some_and(|n| n.to_string_lossy().starts_with(PARTIAL_PREFIX))
    {
        return;
    }
    let (shared, _) = partial_prefixes(path);
    let old_shared = format!("{OLD_PREFIX}{}", &shared[PARTIAL_PREFIX.len()..]);
    let Ok(entries) = std::fs::read_dir(&dir) else { return };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let (rest, old) = if let Some(r) = name.strip_prefix(&shared) {
            (r, false)
        } else if let Some(r) = name.strip_prefix(&old_shared) {
            (r, true)
        } else {
            continue;
        };
        let pid = rest.split('.').next().and_then(|p| p.parse::<u32>().ok());
        let Some(pid) = pid else { continue };
        if pid == std::process::id() || process_alive(pid) {
            continue;
        }
        if old && std::fs::symlink_metadata(path).is_err() {
            let _ = std::fs::rename(e.path(), path);
        } else {
            remove_any(&e.path());
        }
    }
}

/// Writes the file `out` atomically: `fill` writes into a temporary file in
/// the same directory, which is flushed, synced and renamed over the
/// destination only if `fill` succeeds and the destination may still be
/// replaced. On any error the temporary file is removed and an existing file
/// is left untouched.
pub fn write_atomic<F>(out: &Output, fill: F) -> Result<(), CoreError>
where
    F: FnOnce(&mut BufWriter<&mut std::fs::File>) -> Result<(), String>,
{
    let path = out.path();
    let dir = parent_dir(path);
    remove_stale(path);
    let (_, own) = partial_prefixes(path);
    let mut builder = tempfile::Builder::new();
    builder.prefix(&own);
    // Outputs get the usual permissions (0666 less the umask), not the
    // owner-only ones temporary files are created with.
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o666));
    let mut tmp = {
        let mut list = live();
        let tmp = builder.tempfile_in(&dir).map_err(|e| {
            write_err(
                path,
                format!("cannot create a temporary file in {}: {}", dir.display(), io_text(&e)),
            )
        })?;
        list.push(tmp.path().to_path_buf());
        tmp
    };
    let tmp_path = tmp.path().to_path_buf();
    let result = (|| {
        {
            let mut w = BufWriter::new(tmp.as_file_mut());
            fill(&mut w).map_err(|e| write_err(path, e))?;
            w.flush().map_err(|e| write_err(path, io_text(&e)))?;
        }
        tmp.as_file().sync_all().map_err(|e| write_err(path, io_text(&e)))
    })();
    let mut list = live();
    unregister(&mut list, &tmp_path);
    result?;
    out.check_existing()?;
    tmp.persist(path).map_err(|e| write_err(path, io_text(&e.error)))?;
    Ok(())
}

/// Writes the directory `out` atomically: `fill` populates a temporary
/// directory beside it; on success a previous output is moved aside, the
/// new directory renamed into place and the old one removed. On error the
/// temporary directory is removed and the destination is untouched.
pub fn write_dir_atomic<F>(out: &Output, fill: F) -> Result<(), CoreError>
where
    F: FnOnce(&Path) -> Result<(), CoreError>,
{
    let path = out.path();
    let dir = parent_dir(path);
    out.check_existing()?;
    remove_stale(path);
    let (_, own) = partial_prefixes(path);
    let mut builder = tempfile::Builder::new();
    builder.prefix(&own);
    #[cfg(unix)]
    builder.permissions(std::os::unix::fs::PermissionsExt::from_mode(0o777));
    let tmp = {
        let mut list = live();
        let tmp = builder.tempdir_in(&dir).map_err(|e| {
            write_err(
                path,
                format!(
                    "cannot create a temporary directory in {}: {}",
                    dir.display(),
                    io_text(&e)
                ),
            )
        })?;
        list.push(tmp.path().to_path_buf());
        tmp
    };
    let tmp_path = tmp.path().to_path_buf();
    let filled = fill(&tmp_path);
    // Replacing happens with the registry held, so an interruption sees
    // either the old output or the new one, never neither.
    let mut list = live();
    unregister(&mut list, &tmp_path);
    filled?;
    out.check_existing()?;
    let tmp_path = tmp.keep();
    let old = if std::fs::symlink_metadata(path).is_ok() {
        let aside = dir.join(format!("{OLD_PREFIX}{}{}", &own[PARTIAL_PREFIX.len()..], "aside"));
        remove_any(&aside);
        if let Err(e) = std::fs::rename(path, &aside) {
            remove_any(&tmp_path);
            return Err(write_err(path, io_text(&e)));
        }
        Some(aside)
    } else {
        None
    };
    if let Err(e) = std::fs::rename(&tmp_path, path) {
        if let Some(aside) = &old {
            let _ = std::fs::rename(aside, path);
        }
        remove_any(&tmp_path);
        return Err(write_err(path, io_text(&e)));
    }
    // The new output is in place: the previous one, moved aside, is now a
    // temporary like any other, which an interruption while it is being
    // removed (a large directory takes a while) removes too.
    if let Some(aside) = &old {
        list.push(aside.clone());
    }
    drop(list);
    if let Some(aside) = old {
        remove_any(&aside);
        unregister(&mut live(), &aside);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: OutputKind = OutputKind {
        what: "test file",
        dir: false,
        recognise: |p| starts_with_magic(p, &[b"TEST"]),
    };
    const TREE: OutputKind = OutputKind {
        what: "test directory",
        dir: true,
        recognise: |d| dir_holds_only(d, |n| n.starts_with("own-")),
    };

    fn put(out: &Output, bytes: &[u8]) -> Result<(), CoreError> {
        write_atomic(out, |w| w.write_all(bytes).map_err(|e| e.to_string()))
    }

    #[test]
    fn failed_write_keeps_the_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.txt");
        let out = Output::new(&p, TEXT).unwrap();
        put(&out, b"TEST old").unwrap();
        let e = write_atomic(&out, |w| {
            w.write_all(b"half").map_err(|e| e.to_string())?;
            Err("disk full".into())
        });
        assert!(e.is_err());
        assert_eq!(std::fs::read(&p).unwrap(), b"TEST old");
        let leftovers = std::fs::read_dir(dir.path()).unwrap().count();
        assert_eq!(leftovers, 1, "temporary file left behind");
    }

    #[cfg(unix)]
    #[test]
    fn outputs_get_ordinary_permissions() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let (f, d) = (dir.path().join("f"), dir.path().join("d"));
        put(&Output::new(&f, TEXT).unwrap(), b"x").unwrap();
        write_dir_atomic(&Output::new(&d, TREE).unwrap(), |_| Ok(())).unwrap();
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
        let out = Output::new(&p, TREE).unwrap();
        let fill = |name: &'static str| move |d: &Path| std::fs::write(d.join(name), b"1").map_err(|e| write_err(d, e));
        write_dir_atomic(&out, fill("own-a")).unwrap();
        let e = write_dir_atomic(&out, |d| {
            std::fs::write(d.join("own-b"), b"2").unwrap();
            Err(write_err(d, "interrupted"))
        });
        assert!(e.is_err());
        assert!(p.join("own-a").exists() && !p.join("own-b").exists());
        write_dir_atomic(&out, fill("own-c")).unwrap();
        assert!(!p.join("own-a").exists() && p.join("own-c").exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn foreign_outputs_are_refused_unless_forced() {
        let dir = tempfile::tempdir().unwrap();
        let keep = dir.path().join("keep");
        std::fs::create_dir(&keep).unwrap();
        std::fs::write(keep.join("thesis.tex"), b"x").unwrap();
        let e = Output::prepare(&keep, TREE, &[], false).unwrap_err().to_string();
        assert!(e.contains("is not a test directory") && e.contains("--force"), "{e}");
        let file = dir.path().join("notes.txt");
        std::fs::write(&file, b"my notes").unwrap();
        assert!(Output::prepare(&file, TEXT, &[], false).is_err());
        // A file where a directory belongs, and the other way round, are
        // refused even with force.
        assert!(Output::prepare(&file, TREE, &[], true).is_err());
        assert!(Output::prepare(&keep, TEXT, &[], true).is_err());
        // With force, the foreign directory is replaced.
        let out = Output::prepare(&keep, TREE, &[], true).unwrap();
        write_dir_atomic(&out, |_| Ok(())).unwrap();
        assert!(!keep.join("thesis.tex").exists());
        // An output changed into a foreign one between prepare and commit
        // is not replaced.
        let mine = dir.path().join("mine");
        let out = Output::prepare(&mine, TEXT, &[], false).unwrap();
        std::fs::write(&mine, b"someone else's").unwrap();
        assert!(put(&out, b"TEST").is_err());
        assert_eq!(std::fs::read(&mine).unwrap(), b"someone else's");
    }

    #[test]
    fn inputs_are_never_outputs() {
        let dir = tempfile::tempdir().unwrap();
        let input = dir.path().join("in.lf");
        std::fs::create_dir(&input).unwrap();
        std::fs::write(input.join("own-1"), b"").unwrap();
        let scene = dir.path().join("scene.obj");
        std::fs::write(&scene, b"TEST").unwrap();
        std::fs::create_dir(dir.path().join("x")).unwrap();
        for (out, kind, inp) in [
            (scene.clone(), TEXT, &scene),
            (input.join("own-2"), TEXT, &input),
            (dir.path().to_path_buf(), TREE, &scene),
            (dir.path().join("x").join("..").join("scene.obj"), TEXT, &scene),
        ] {
            let e = Output::prepare(&out, kind, &[inp], true).unwrap_err().to_string();
            assert!(e.contains("input"), "{e}");
        }
    }

    #[test]
    fn missing_or_unwritable_directories_are_found_before_the_work() {
        let dir = tempfile::tempdir().unwrap();
        let e = Output::prepare(&dir.path().join("no/such/out"), TEXT, &[], false)
            .unwrap_err()
            .to_string();
        assert!(e.contains("does not exist"), "{e}");
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let ro = dir.path().join("ro");
            std::fs::create_dir(&ro).unwrap();
            std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
            // Root may write anyway; the check is then rightly silent.
            let probe = std::fs::write(ro.join("probe"), b"").is_ok();
            let r = Output::prepare(&ro.join("out"), TEXT, &[], false);
            assert_eq!(r.is_ok(), probe);
        }
    }

    #[cfg(unix)]
    #[test]
    fn devices_fifos_and_directories_are_not_inputs() {
        let dir = tempfile::tempdir().unwrap();
        let fifo = dir.path().join("fifo");
        let c = std::ffi::CString::new(fifo.to_str().unwrap()).unwrap();
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o644) }, 0);
        for (p, what) in [
            (Path::new("/dev/zero"), "character device"),
            (fifo.as_path(), "FIFO"),
            (dir.path(), "directory"),
        ] {
            let e = read_input(p, 1024, "scene").unwrap_err().to_string();
            assert!(e.contains(what), "{e}");
        }
        let big = dir.path().join("big");
        std::fs::write(&big, vec![b'x'; 2000]).unwrap();
        assert!(read_input(&big, 1000, "camera file")
            .unwrap_err()
            .to_string()
            .contains("larger"));
        assert_eq!(read_input(&big, 2000, "camera file").unwrap().len(), 2000);
    }

    #[test]
    fn stale_partials_of_ended_processes_are_removed() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("out.vlf");
        // A pid that cannot be running (beyond Linux's pid_max).
        let dead = dir.path().join(".lf-partial-out.vlf.99999999.abcd");
        std::fs::write(&dead, b"half").unwrap();
        let mine = dir
            .path()
            .join(format!(".lf-partial-out.vlf.{}.live", std::process::id()));
        std::fs::write(&mine, b"in progress").unwrap();
        let other = dir.path().join(".lf-partial-other.vlf.99999999.abcd");
        std::fs::write(&other, b"").unwrap();
        put(&Output::new(&p, TEXT).unwrap(), b"TEST").unwrap();
        assert!(!dead.exists() && mine.exists() && other.exists());
        // A previous output moved aside by a process killed mid-replace is
        // put back where it belongs.
        let q = dir.path().join("lf");
        let aside = dir.path().join(".lf-old-lf.99999999.aside");
        std::fs::create_dir(&aside).unwrap();
        std::fs::write(aside.join("own-x"), b"").unwrap();
        remove_stale(&q);
        assert!(q.join("own-x").exists() && !aside.exists());
    }
}
