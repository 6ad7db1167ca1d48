//! The one writer of every file soltex outputs (frames, EXR, the contact sheet, stitched
//! frames): bytes in memory ([`write_atomic`]) or streamed by the caller
//! ([`write_atomic_with`], through a buffered writer that can also seek) become a complete
//! file at the target, or nothing changes there. Knows nothing about image formats.
//!
//! # How a file is written
//!
//! 1. The target is inspected without following links: if something exists there that is not
//!    a regular file (a directory, a FIFO, a device, a socket, or a symbolic link to anything),
//!    the write is refused ([`ImageError::NotRegular`]). The CLI calls [`check_target`] before
//!    rendering too, so such an output is refused before any work; the writer checks again
//!    just before the rename.
//! 2. On Linux the bytes go to an **anonymous** file in the target's directory
//!    (`O_TMPFILE`), are written and `fsync`ed. The file has no name while it is written: a
//!    crash or `SIGKILL` at any moment, or a streaming caller's error half-way, leaves
//!    nothing behind. Then it is given a name with
//!    `linkat` from `/proc/self/fd/N` (`AT_SYMLINK_FOLLOW`): straight at the target when no
//!    file is there (`linkat` never replaces nor follows anything), else at a random
//!    temporary name which is then `rename`d over the target.
//! 3. Where `O_TMPFILE` is not available (other systems, some file systems), the temporary is
//!    created with `O_CREAT | O_EXCL | O_NOFOLLOW` under a random name, written, `fsync`ed
//!    and renamed over the target; any failure (the caller's included) removes it. (Should
//!    an anonymous file be written but impossible to name, its bytes are copied into such a
//!    temporary: the caller's closure runs exactly once.)
//!
//! Temporary names are `.<target name>.<pid>-<16 hex digits>.soltex-tmp` beside the target,
//! the digits from the operating system's random source ([`getrandom`]), so they cannot be
//! predicted; the target-name part is cut so that the whole name stays within
//! [`NAME_MAX`] bytes. A name that exists (a planted symlink, another writer's temporary) is
//! never opened, followed nor replaced: creation fails with `EEXIST` and another name is
//! drawn. Two writers of one folder, in one process or several, never share a temporary.
//!
//! # Signals and crashes
//!
//! Every temporary name this process has created and not yet renamed is listed in a
//! registry. [`abandon`] (called by the CLI's signal thread on SIGINT/SIGTERM) removes them
//! and makes later writes fail with [`ImageError::Interrupted`] instead of publishing
//! anything; creating, renaming and abandoning hold one lock, so no temporary is created or
//! published after `abandon` has run. A temporary a killed process left behind (possible only
//! in the fallback, or between `linkat` and `rename`) is removed by the next write into its
//! folder: [`remove_stale_temporaries`] deletes regular files of this naming, owned by this
//! user, whose process no longer exists. (A writer in another PID namespace sharing the folder
//! would look dead: its temporary would be removed and its rename would fail with an error,
//! never a partial file.)

use crate::ImageError;
use std::ffi::{OsStr, OsString};
use std::fs;
use std::io::{self, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::{Mutex, MutexGuard};

/// The longest file name (in bytes) the writer creates: Linux's and most file systems'.
pub const NAME_MAX: usize = 255;

/// The end of every temporary name.
const TEMP_SUFFIX: &str = ".soltex-tmp";

/// Hex digits of randomness in a temporary name (64 bits).
const RANDOM_DIGITS: usize = 16;

/// How many random names are tried before giving up (each failure is a name that exists).
const NAME_TRIES: usize = 64;

/// The directory `path` will be written into (`.` for a bare file name).
pub fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Fails with [`ImageError::MissingDirectory`] or [`ImageError::NotADirectory`] naming the
/// directory when `path`'s directory does not exist or is not a directory.
pub fn check_directory(path: &Path) -> Result<(), ImageError> {
    let dir = parent_dir(path);
    if dir.is_dir() {
        Ok(())
    } else if dir.exists() {
        Err(ImageError::NotADirectory { dir })
    } else {
        Err(ImageError::MissingDirectory { dir })
    }
}

/// Fails with [`ImageError::NotRegular`] when something that is not a regular file exists at
/// `path` (looked at without following a symbolic link: a link is refused whatever it points
/// to), and with [`ImageError::Io`] when `path` cannot be inspected. A missing file or a
/// regular file is fine: the writer creates or replaces it.
pub fn check_target(path: &Path) -> Result<(), ImageError> {
    match fs::symlink_metadata(path) {
        Ok(meta) if meta.file_type().is_file() => Ok(()),
        Ok(meta) => Err(ImageError::NotRegular {
            path: path.to_path_buf(),
            what: describe(path, meta.file_type()),
        }),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(()),
        Err(source) => Err(ImageError::Io {
            action: "inspect",
            path: path.to_path_buf(),
            source,
        }),
    }
}

/// "a directory", "a named pipe (FIFO)", "a symbolic link to `/etc/passwd`", …
fn describe(path: &Path, ft: fs::FileType) -> String {
    if ft.is_symlink() {
        return match fs::read_link(path) {
            Ok(to) => format!("a symbolic link to `{}`", to.display()),
            Err(_) => "a symbolic link".to_string(),
        };
    }
    if ft.is_dir() {
        return "a directory".to_string();
    }
    #[cfg(unix)]
    {
        use std::os::unix::fs::FileTypeExt;
        if ft.is_fifo() {
            return "a named pipe (FIFO)".to_string();
        }
        if ft.is_char_device() {
            return "a character device".to_string();
        }
        if ft.is_block_device() {
            return "a block device".to_string();
        }
        if ft.is_socket() {
            return "a socket".to_string();
        }
    }
    "not a regular file".to_string()
}

/// Writes `bytes` to `path` atomically (see the module doc): either the complete file appears
/// at `path` or `path` is left as it was, and no temporary remains. The error names the file
/// or directory at fault.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ImageError> {
    write_atomic_with(path, |w| w.write_all(bytes).map_err(io_err("write", path)))
}

/// What [`write_atomic_with`] hands its caller: a buffered writer of the file being made, which
/// can seek too (an EXR's offset table is written last, at its start).
pub trait WriteSeek: Write + Seek {}
impl<T: Write + Seek + ?Sized> WriteSeek for T {}

/// Writes the file at `path` atomically from what `fill` writes (see the module doc), with
/// the guarantees of [`write_atomic`]: only the complete file ever appears at `path`; when
/// `fill` fails (its error is returned as it is), when the write fails or the process is
/// interrupted, `path` is left as it was and no temporary remains. `fill` runs once, writing
/// through a [`std::io::BufWriter`], so the file is never held in memory.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn WriteSeek) -> Result<(), ImageError>,
) -> Result<(), ImageError> {
    let mut fill = Some(fill);
    write_with_fill(
        &REGISTRY,
        path,
        &mut |w| match fill.take() {
            Some(f) => f(w),
            None => Err(io_err("write", path)(io::Error::other(
                "the file's contents were asked for twice",
            ))),
        },
        Strategy::Best,
        &mut || temp_name(path.file_name().unwrap_or_default()),
    )
}

/// The caller's writing of a file's contents, called once per write.
type Fill<'a> = &'a mut dyn FnMut(&mut dyn WriteSeek) -> Result<(), ImageError>;

/// Writes the contents `fill` gives into `file` through a buffer, then syncs it.
fn fill_file(file: &mut fs::File, fill: Fill, path: &Path) -> Result<(), ImageError> {
    let mut w = io::BufWriter::with_capacity(1 << 16, &mut *file);
    fill(&mut w)?;
    w.flush().map_err(io_err("write", path))?;
    drop(w);
    file.sync_all().map_err(io_err("write", path))
}

/// Called when the process is about to exit on a signal: removes every temporary this
/// process has created and not yet renamed, and makes every later write (or the publication
/// of one in progress) fail with [`ImageError::Interrupted`]. Returns how many temporaries it
/// removed. Safe to call from any thread (not from a signal handler itself).
pub fn abandon() -> usize {
    REGISTRY.abandon()
}

/// A fresh temporary name for a file named `target`: `.<target>.<pid>-<random>.soltex-tmp`,
/// the target part cut (at a character boundary when it is UTF-8) so that the whole name
/// stays within [`NAME_MAX`] bytes.
pub fn temp_name(target: &OsStr) -> OsString {
    temp_name_from(target, std::process::id(), &random_hex())
}

fn temp_name_from(target: &OsStr, pid: u32, random: &str) -> OsString {
    let tail = format!(".{pid}-{random}{TEMP_SUFFIX}");
    let room = NAME_MAX - 1 - tail.len();
    let mut name = OsString::from(".");
    name.push(truncate(target, room));
    name.push(tail);
    name
}

/// The first `max` bytes of `name`, cut back to a character boundary when it is UTF-8.
fn truncate(name: &OsStr, max: usize) -> OsString {
    if let Some(s) = name.to_str() {
        let mut n = s.len().min(max);
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        return OsString::from(&s[..n]);
    }
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        let b = name.as_bytes();
        OsStr::from_bytes(&b[..b.len().min(max)]).to_os_string()
    }
    #[cfg(not(unix))]
    {
        let s = name.to_string_lossy();
        let mut n = s.len().min(max);
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        OsString::from(&s[..n])
    }
}

/// 16 hex digits from the operating system's random source. Should that fail (it does not on
/// any supported system), std's randomly keyed hasher over the time stands in.
fn random_hex() -> String {
    let mut bytes = [0u8; RANDOM_DIGITS / 2];
    let value = match getrandom::fill(&mut bytes) {
        Ok(()) => u64::from_le_bytes(bytes),
        Err(_) => {
            use std::hash::{BuildHasher, Hasher};
            let mut h = std::collections::hash_map::RandomState::new().build_hasher();
            h.write_u128(
                std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0, |d| d.as_nanos()),
            );
            h.finish()
        }
    };
    format!("{value:016x}")
}

/// The process id written in `name` when it is a temporary name of this writer.
fn temp_name_pid(name: &OsStr) -> Option<u32> {
    let b = name.as_encoded_bytes();
    let rest = b.strip_prefix(b".")?.strip_suffix(TEMP_SUFFIX.as_bytes())?;
    let (rest, random) = rest.split_at_checked(rest.len().checked_sub(RANDOM_DIGITS)?)?;
    if !random.iter().all(u8::is_ascii_hexdigit) {
        return None;
    }
    let rest = rest.strip_suffix(b"-")?;
    let dot = rest.iter().rposition(|&c| c == b'.')?;
    let digits = &rest[dot + 1..];
    if digits.is_empty() || !digits.iter().all(u8::is_ascii_digit) {
        return None;
    }
    std::str::from_utf8(digits).ok()?.parse().ok()
}

/// Removes from `dir` the temporaries of this writer that a killed process left: regular
/// files (not links) named `.<name>.<pid>-<random>.soltex-tmp`, owned by this user, whose
/// process `<pid>` no longer exists. Another live soltex's temporaries (a concurrent batch)
/// are kept, and so are this process's own. Returns how many were removed; a folder that
/// cannot be read is left alone. (On systems other than Unix nothing is removed: whether the
/// writer is alive cannot be known.)
pub fn remove_stale_temporaries(dir: &Path) -> usize {
    let Ok(entries) = fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(pid) = temp_name_pid(&name) else {
            continue;
        };
        if pid == std::process::id() {
            continue;
        }
        let path = dir.join(&name);
        let Ok(meta) = fs::symlink_metadata(&path) else {
            continue;
        };
        if meta.file_type().is_file() && imp::owned_by_me(&meta) && !imp::process_exists(pid) {
            // `unlink` removes the name, never what a link points to.
            if fs::remove_file(&path).is_ok() {
                removed += 1;
            }
        }
    }
    removed
}

/// Folders this process has already swept for stale temporaries (once each is enough).
static SWEPT: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn sweep_once(dir: &Path) {
    let mut swept = SWEPT.lock().unwrap_or_else(|p| p.into_inner());
    if !swept.iter().any(|d| d == dir) {
        swept.push(dir.to_path_buf());
        drop(swept);
        remove_stale_temporaries(dir);
    }
}

/// The live temporaries of one process, and whether it is stopping.
struct Registry {
    state: Mutex<Live>,
}

struct Live {
    abandoned: bool,
    names: Vec<PathBuf>,
}

static REGISTRY: Registry = Registry::new();

impl Registry {
    const fn new() -> Registry {
        Registry {
            state: Mutex::new(Live {
                abandoned: false,
                names: Vec::new(),
            }),
        }
    }

    fn lock(&self) -> MutexGuard<'_, Live> {
        self.state.lock().unwrap_or_else(|p| p.into_inner())
    }

    fn abandon(&self) -> usize {
        let mut live = self.lock();
        live.abandoned = true;
        live.names
            .drain(..)
            .filter(|p| fs::remove_file(p).is_ok())
            .count()
    }
}

impl Live {
    fn forget(&mut self, path: &Path) {
        self.names.retain(|p| p != path);
    }
}

/// How the bytes reach the file system.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Strategy {
    /// An anonymous file (`O_TMPFILE`) where the system has it, else a named temporary.
    Best,
    /// A named temporary created exclusively (the fallback; forced by tests).
    #[cfg(test)]
    Named,
}

fn io_err(action: &'static str, path: &Path) -> impl FnOnce(io::Error) -> ImageError {
    let path = path.to_path_buf();
    move |source| ImageError::Io {
        action,
        path,
        source,
    }
}

#[cfg(test)]
fn write_with(
    registry: &Registry,
    path: &Path,
    bytes: &[u8],
    strategy: Strategy,
    names: &mut dyn FnMut() -> OsString,
) -> Result<(), ImageError> {
    let fill = &mut |w: &mut dyn WriteSeek| w.write_all(bytes).map_err(io_err("write", path));
    write_with_fill(registry, path, fill, strategy, names)
}

fn write_with_fill(
    registry: &Registry,
    path: &Path,
    fill: Fill,
    strategy: Strategy,
    names: &mut dyn FnMut() -> OsString,
) -> Result<(), ImageError> {
    let interrupted = || ImageError::Interrupted {
        path: path.to_path_buf(),
    };
    if registry.lock().abandoned {
        return Err(interrupted());
    }
    check_directory(path)?;
    check_target(path)?;
    let Some(name) = path.file_name() else {
        return Err(io_err("write", path)(io::Error::new(
            io::ErrorKind::InvalidInput,
            "the path does not end in a file name",
        )));
    };
    let dir = parent_dir(path);
    sweep_once(&dir);
    let job = Job {
        registry,
        path,
        dir: &dir,
        name,
        interrupted: &interrupted,
    };
    imp::write(&job, fill, strategy, names)
}

/// One write in progress: where it goes and whom to tell.
struct Job<'a> {
    registry: &'a Registry,
    path: &'a Path,
    dir: &'a Path,
    name: &'a OsStr,
    interrupted: &'a dyn Fn() -> ImageError,
}

#[cfg(unix)]
#[path = "unix.rs"]
mod imp;

#[cfg(not(unix))]
#[path = "portable.rs"]
mod imp;

#[cfg(test)]
mod tests;
