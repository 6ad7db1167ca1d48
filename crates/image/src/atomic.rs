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
    /// An anonymous file (`O_TMPFILE`) where the system has it, else [`Strategy::Named`].
    Best,
    /// A named temporary created exclusively (the fallback; forced by tests).
    #[cfg_attr(not(test), allow(dead_code))]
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
mod imp {
    use super::{Fill, Job, NAME_TRIES, Strategy, check_target, fill_file, io_err};
    use crate::ImageError;
    use rustix::fs::{self as rfs, AtFlags, Mode, OFlags};
    use rustix::io::Errno;
    use std::ffi::OsString;
    use std::fs::File;
    use std::io;
    use std::os::fd::OwnedFd;

    pub(super) fn owned_by_me(meta: &std::fs::Metadata) -> bool {
        use std::os::unix::fs::MetadataExt;
        meta.uid() == rustix::process::geteuid().as_raw()
    }

    /// Whether process `pid` exists (`kill(pid, 0)`; "not permitted" means it does).
    pub(super) fn process_exists(pid: u32) -> bool {
        let Some(pid) = i32::try_from(pid)
            .ok()
            .and_then(rustix::process::Pid::from_raw)
        else {
            return false;
        };
        !matches!(rustix::process::test_kill_process(pid), Err(Errno::SRCH))
    }

    /// The target's directory, opened to create files in it (`O_PATH` when it cannot be read).
    fn open_dir(job: &Job) -> Result<OwnedFd, ImageError> {
        let flags = OFlags::DIRECTORY | OFlags::CLOEXEC;
        match rfs::openat(rfs::CWD, job.dir, flags | OFlags::RDONLY, Mode::empty()) {
            #[cfg(any(target_os = "linux", target_os = "android"))]
            Err(Errno::ACCESS) => {
                rfs::openat(rfs::CWD, job.dir, flags | OFlags::PATH, Mode::empty())
            }
            r => r,
        }
        .map_err(|e| io_err("open the directory", job.dir)(e.into()))
    }

    /// Permission bits of a new file: what `umask` leaves of rw-rw-rw-, as `File::create`.
    const NEW_FILE: Mode = Mode::from_raw_mode(0o666);

    pub(super) fn write(
        job: &Job,
        fill: Fill,
        strategy: Strategy,
        names: &mut dyn FnMut() -> OsString,
    ) -> Result<(), ImageError> {
        let dirfd = open_dir(job)?;
        #[cfg(any(target_os = "linux", target_os = "android"))]
        if strategy == Strategy::Best {
            // Read-write: should the file prove impossible to name, it is read back.
            let flags = OFlags::TMPFILE | OFlags::RDWR | OFlags::CLOEXEC;
            match rfs::openat(&dirfd, ".", flags, NEW_FILE) {
                Ok(fd) => {
                    let mut file = File::from(fd);
                    if let Some(done) = anonymous(job, &dirfd, &mut file, fill, names) {
                        return done;
                    }
                    // Written but unnamable: its bytes go to a named temporary.
                    let copy = &mut |w: &mut dyn super::WriteSeek| {
                        use std::io::Seek;
                        file.rewind()
                            .and_then(|()| io::copy(&mut file, w))
                            .map(|_| ())
                            .map_err(io_err("write", job.path))
                    };
                    return named(job, &dirfd, copy, names);
                }
                // The "not supported here" answers of O_TMPFILE: use a named temporary.
                Err(Errno::OPNOTSUPP | Errno::ISDIR | Errno::NOENT | Errno::INVAL) => {}
                Err(e) => return Err(io_err("create a file in", job.dir)(e.into())),
            }
        }
        #[cfg(not(any(target_os = "linux", target_os = "android")))]
        let _ = strategy;
        named(job, &dirfd, fill, names)
    }

    /// Writes through an anonymous file, then names it. `None` when this system cannot give
    /// an anonymous file a name (no `/proc`, no `AT_EMPTY_PATH` permission): `file` holds the
    /// complete contents and the caller falls back to a named temporary.
    #[cfg(any(target_os = "linux", target_os = "android"))]
    fn anonymous(
        job: &Job,
        dirfd: &OwnedFd,
        file: &mut File,
        fill: Fill,
        names: &mut dyn FnMut() -> OsString,
    ) -> Option<Result<(), ImageError>> {
        if let Err(e) = fill_file(file, fill, job.path) {
            return Some(Err(e));
        }
        let file = &*file;
        // Straight at the target when nothing is there: nothing but the finished file ever
        // bears a name. `linkat` fails if the name exists, whatever it is.
        if matches!(
            rfs::statat(dirfd, job.name, AtFlags::SYMLINK_NOFOLLOW),
            Err(Errno::NOENT)
        ) {
            let live = job.registry.lock();
            if live.abandoned {
                return Some(Err((job.interrupted)()));
            }
            match link_anonymous(file, dirfd, job.name) {
                Ok(()) => {
                    drop(live);
                    let _ = rfs::fsync(dirfd);
                    return Some(Ok(()));
                }
                Err(Errno::EXIST) => {} // created meanwhile: replace it below
                Err(e) if cannot_link(e) => return None,
                Err(e) => return Some(Err(io_err("create", job.path)(e.into()))),
            }
        }
        for _ in 0..NAME_TRIES {
            let tmp = names();
            let mut live = job.registry.lock();
            if live.abandoned {
                return Some(Err((job.interrupted)()));
            }
            match link_anonymous(file, dirfd, &tmp) {
                Ok(()) => {
                    live.names.push(job.dir.join(&tmp));
                    drop(live);
                    return Some(rename_into_place(job, dirfd, &tmp));
                }
                Err(Errno::EXIST) => continue,
                Err(e) if cannot_link(e) => return None,
                Err(e) => return Some(Err(io_err("create a file in", job.dir)(e.into()))),
            }
        }
        Some(Err(too_many(job)))
    }

    /// Errors of [`link_anonymous`] that say "not possible on this system".
    #[cfg(any(target_os = "linux", target_os = "android"))]
    fn cannot_link(e: Errno) -> bool {
        matches!(
            e,
            Errno::NOENT | Errno::PERM | Errno::OPNOTSUPP | Errno::INVAL
        )
    }

    /// Gives the anonymous `file` the name `name` in `dirfd`: `linkat` through
    /// `/proc/self/fd/N`, or with `AT_EMPTY_PATH` where `/proc` is not mounted.
    #[cfg(any(target_os = "linux", target_os = "android"))]
    fn link_anonymous(file: &File, dirfd: &OwnedFd, name: &std::ffi::OsStr) -> Result<(), Errno> {
        use std::os::fd::{AsFd, AsRawFd};
        let proc = format!("/proc/self/fd/{}", file.as_raw_fd());
        match rfs::linkat(
            rfs::CWD,
            proc.as_str(),
            dirfd,
            name,
            AtFlags::SYMLINK_FOLLOW,
        ) {
            Err(Errno::NOENT) if !std::path::Path::new("/proc/self/fd").is_dir() => {
                rfs::linkat(file.as_fd(), "", dirfd, name, AtFlags::EMPTY_PATH)
            }
            r => r,
        }
    }

    /// The fallback: a temporary created exclusively (`O_EXCL | O_NOFOLLOW`) under a random
    /// name, written, synced and renamed over the target.
    fn named(
        job: &Job,
        dirfd: &OwnedFd,
        fill: Fill,
        names: &mut dyn FnMut() -> OsString,
    ) -> Result<(), ImageError> {
        let flags =
            OFlags::CREATE | OFlags::EXCL | OFlags::NOFOLLOW | OFlags::WRONLY | OFlags::CLOEXEC;
        for _ in 0..NAME_TRIES {
            let tmp = names();
            let mut live = job.registry.lock();
            if live.abandoned {
                return Err((job.interrupted)());
            }
            let fd = match rfs::openat(dirfd, &tmp, flags, NEW_FILE) {
                Ok(fd) => fd,
                Err(Errno::EXIST) => continue,
                Err(e) => return Err(io_err("create a file in", job.dir)(e.into())),
            };
            let tmp_path = job.dir.join(&tmp);
            live.names.push(tmp_path.clone());
            drop(live);
            let mut file = File::from(fd);
            if let Err(e) = fill_file(&mut file, fill, job.path) {
                drop(file);
                remove_temporary(job, dirfd, &tmp);
                return Err(e);
            }
            drop(file);
            return rename_into_place(job, dirfd, &tmp);
        }
        Err(too_many(job))
    }

    fn too_many(job: &Job) -> ImageError {
        io_err("create a file in", job.dir)(io::Error::new(
            io::ErrorKind::AlreadyExists,
            format!("{NAME_TRIES} random temporary names were all taken"),
        ))
    }

    fn remove_temporary(job: &Job, dirfd: &OwnedFd, tmp: &std::ffi::OsStr) {
        let mut live = job.registry.lock();
        let _ = rfs::unlinkat(dirfd, tmp, AtFlags::empty());
        live.forget(&job.dir.join(tmp));
    }

    /// Renames the complete temporary `tmp` over the target, after checking once more that
    /// the target is not something other than a regular file.
    fn rename_into_place(
        job: &Job,
        dirfd: &OwnedFd,
        tmp: &std::ffi::OsStr,
    ) -> Result<(), ImageError> {
        if let Err(e) = check_target(job.path) {
            remove_temporary(job, dirfd, tmp);
            return Err(e);
        }
        let mut live = job.registry.lock();
        if live.abandoned {
            // `abandon` has removed the temporary already.
            return Err((job.interrupted)());
        }
        let renamed = rfs::renameat(dirfd, tmp, dirfd, job.name);
        if renamed.is_err() {
            let _ = rfs::unlinkat(dirfd, tmp, AtFlags::empty());
        }
        live.forget(&job.dir.join(tmp));
        drop(live);
        renamed.map_err(|e| io_err("replace", job.path)(e.into()))?;
        let _ = rfs::fsync(dirfd);
        Ok(())
    }
}

#[cfg(not(unix))]
mod imp {
    use super::{Fill, Job, NAME_TRIES, Strategy, check_target, fill_file, io_err};
    use crate::ImageError;
    use std::ffi::OsString;
    use std::fs::{self, OpenOptions};
    use std::io;

    pub(super) fn owned_by_me(_: &fs::Metadata) -> bool {
        false
    }

    pub(super) fn process_exists(_: u32) -> bool {
        true
    }

    pub(super) fn write(
        job: &Job,
        fill: Fill,
        _: Strategy,
        names: &mut dyn FnMut() -> OsString,
    ) -> Result<(), ImageError> {
        for _ in 0..NAME_TRIES {
            let tmp = job.dir.join(names());
            let mut live = job.registry.lock();
            if live.abandoned {
                return Err((job.interrupted)());
            }
            let mut file = match OpenOptions::new().write(true).create_new(true).open(&tmp) {
                Ok(f) => f,
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists => continue,
                Err(e) => return Err(io_err("create a file in", job.dir)(e)),
            };
            live.names.push(tmp.clone());
            drop(live);
            let written = fill_file(&mut file, fill, job.path);
            drop(file);
            let result = written.and_then(|()| check_target(job.path));
            let mut live = job.registry.lock();
            let result = result.and_then(|()| {
                if live.abandoned {
                    Err((job.interrupted)())
                } else {
                    fs::rename(&tmp, job.path).map_err(io_err("replace", job.path))
                }
            });
            if result.is_err() {
                let _ = fs::remove_file(&tmp);
            }
            live.forget(&tmp);
            return result;
        }
        Err(io_err("create a file in", job.dir)(io::Error::new(
            io::ErrorKind::AlreadyExists,
            "random temporary names were all taken",
        )))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{OutputOptions, write_frame};
    use soltex_raster::Frame;
    use std::sync::atomic::{AtomicU64, Ordering};

    /// A fresh empty directory under the system temp dir, removed on drop.
    pub(crate) struct TempDir(pub PathBuf);
    impl TempDir {
        pub(crate) fn new(tag: &str) -> TempDir {
            static N: AtomicU64 = AtomicU64::new(0);
            let n = N.fetch_add(1, Ordering::Relaxed);
            let dir =
                std::env::temp_dir().join(format!("soltex-image-{tag}-{}-{n}", std::process::id()));
            let _ = fs::remove_dir_all(&dir);
            fs::create_dir_all(&dir).unwrap();
            TempDir(dir)
        }
        fn entries(&self) -> Vec<String> {
            let mut v: Vec<String> = fs::read_dir(&self.0)
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect();
            v.sort();
            v
        }
    }
    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = fs::remove_dir_all(&self.0);
        }
    }

    fn frame() -> Frame {
        Frame::filled(4, 3, glam::Vec3::new(0.5, 0.5, 1.0))
    }

    const BOTH: [Strategy; 2] = [Strategy::Best, Strategy::Named];

    /// Writes with a private registry and random names.
    fn write(strategy: Strategy, path: &Path, bytes: &[u8]) -> Result<(), ImageError> {
        let registry = Registry::new();
        write_with(&registry, path, bytes, strategy, &mut || {
            temp_name(path.file_name().unwrap())
        })
    }

    /// Streams `fill`'s output with a private registry and random names.
    fn write_streamed(
        registry: &Registry,
        strategy: Strategy,
        path: &Path,
        fill: &mut dyn FnMut(&mut dyn WriteSeek) -> Result<(), ImageError>,
    ) -> Result<(), ImageError> {
        write_with_fill(registry, path, fill, strategy, &mut || {
            temp_name(path.file_name().unwrap())
        })
    }

    /// A streamed write of many pieces (past the buffer, with a seek back as EXR does) gives
    /// exactly those bytes; one failing half-way (the caller's error, or an interruption)
    /// leaves the old file and nothing else, and its error comes back as it was.
    #[test]
    fn streamed_writes_are_whole_or_nothing() {
        use std::io::SeekFrom;
        for s in BOTH {
            let dir = TempDir::new("stream");
            let p = dir.0.join("big.exr");
            let piece: Vec<u8> = (0..=255u8).cycle().take(10_007).collect();
            let registry = Registry::new();
            write_streamed(&registry, s, &p, &mut |w| {
                w.write_all(b"HEAD").unwrap();
                for _ in 0..300 {
                    w.write_all(&piece).unwrap();
                }
                w.seek(SeekFrom::Start(0)).unwrap();
                w.write_all(b"head").unwrap();
                Ok(())
            })
            .unwrap();
            let got = fs::read(&p).unwrap();
            assert_eq!(got.len(), 4 + 300 * piece.len(), "{s:?}");
            assert_eq!(&got[..4], b"head", "{s:?}");
            assert!(got[4..].chunks(piece.len()).all(|c| c == piece), "{s:?}");
            assert_eq!(dir.entries(), vec!["big.exr"], "{s:?}");
            // The caller fails after 3 MB: the old file stays, no temporary remains.
            let mut calls = 0;
            let err = write_streamed(&registry, s, &p, &mut |w| {
                calls += 1;
                for _ in 0..300 {
                    w.write_all(&[b'x'; 10_000]).unwrap();
                }
                Err(ImageError::BadFrame("tile 3 does not decode".into()))
            })
            .unwrap_err();
            assert!(
                matches!(&err, ImageError::BadFrame(m) if m == "tile 3 does not decode"),
                "{s:?}: {err:?}"
            );
            assert_eq!(calls, 1);
            assert_eq!(fs::read(&p).unwrap(), got, "{s:?}");
            assert_eq!(dir.entries(), vec!["big.exr"], "{s:?}");
            // Interrupted (SIGINT's `abandon`) while the caller writes: nothing is published,
            // and the named temporary, if any, is gone.
            let err = write_streamed(&registry, s, &p, &mut |w| {
                w.write_all(&[b'y'; 100_000]).unwrap();
                registry.abandon();
                w.write_all(&[b'y'; 100_000]).unwrap();
                Ok(())
            })
            .unwrap_err();
            assert!(
                matches!(err, ImageError::Interrupted { .. }),
                "{s:?}: {err:?}"
            );
            assert_eq!(fs::read(&p).unwrap(), got, "{s:?}");
            assert_eq!(dir.entries(), vec!["big.exr"], "{s:?}");
            assert!(registry.lock().names.is_empty());
        }
    }

    #[test]
    fn writes_and_replaces_leaving_only_the_target() {
        let dir = TempDir::new("ok");
        let png = dir.0.join("out.png");
        write_frame(&png, &frame(), &OutputOptions::default()).unwrap();
        let exr = dir.0.join("out.EXR");
        write_frame(&exr, &frame(), &OutputOptions::default()).unwrap();
        assert_eq!(dir.entries(), vec!["out.EXR", "out.png"]);
        let img = image::open(&png).unwrap().to_rgba8();
        assert_eq!(img.get_pixel(0, 0).0, [188, 188, 255, 255]);
        // Overwrite an existing file.
        fs::write(&png, b"old").unwrap();
        write_frame(&png, &frame(), &OutputOptions::default()).unwrap();
        assert!(image::open(&png).is_ok());
        assert_eq!(dir.entries(), vec!["out.EXR", "out.png"]);
        // Both ways of writing, new name and replaced file.
        for s in BOTH {
            let p = dir.0.join(format!("{s:?}.bin"));
            write(s, &p, b"first").unwrap();
            write(s, &p, b"second").unwrap();
            assert_eq!(fs::read(&p).unwrap(), b"second");
        }
        assert_eq!(
            dir.entries(),
            vec!["Best.bin", "Named.bin", "out.EXR", "out.png"]
        );
    }

    #[test]
    fn rgba_pictures_are_written_as_png_only() {
        let dir = TempDir::new("sheet");
        let img = image::RgbaImage::from_pixel(3, 2, image::Rgba([1, 2, 3, 255]));
        crate::write_png_image(&dir.0.join("sheet.png"), &img).unwrap();
        assert_eq!(
            image::open(dir.0.join("sheet.png")).unwrap().to_rgba8(),
            img
        );
        assert!(crate::write_png_image(&dir.0.join("sheet.exr"), &img).is_err());
        let empty = image::RgbaImage::new(0, 0);
        assert!(crate::write_png_image(&dir.0.join("empty.png"), &empty).is_err());
        assert_eq!(dir.entries(), vec!["sheet.png"]);
    }

    #[test]
    fn bad_extension_fails_before_any_work() {
        let dir = TempDir::new("ext");
        let err =
            write_frame(&dir.0.join("out.jpg"), &frame(), &OutputOptions::default()).unwrap_err();
        assert!(matches!(err, ImageError::UnsupportedExtension { .. }));
        assert!(err.to_string().contains("out.jpg"), "{err}");
        // Even with a frame that could not be encoded, the extension is reported first.
        let mut bad = frame();
        bad.rgba.clear();
        let err =
            write_frame(&dir.0.join("out.tiff"), &bad, &OutputOptions::default()).unwrap_err();
        assert!(matches!(err, ImageError::UnsupportedExtension { .. }));
        assert!(dir.entries().is_empty());
    }

    #[test]
    fn missing_directory_is_named_and_nothing_is_written() {
        let dir = TempDir::new("missing");
        let target = dir.0.join("nope").join("out.png");
        let err = write_frame(&target, &frame(), &OutputOptions::default()).unwrap_err();
        assert!(matches!(err, ImageError::MissingDirectory { .. }));
        assert!(err.to_string().contains("nope"), "{err}");
        assert!(dir.entries().is_empty());
        fs::write(dir.0.join("file"), b"").unwrap();
        let err = write_frame(
            &dir.0.join("file/out.png"),
            &frame(),
            &OutputOptions::default(),
        )
        .unwrap_err();
        assert!(matches!(err, ImageError::NotADirectory { .. }), "{err:?}");
        assert!(err.to_string().contains("file`: not a directory"), "{err}");
    }

    #[test]
    fn failed_encode_leaves_nothing() {
        let dir = TempDir::new("nan");
        let mut f = frame();
        f.rgba[5][0] = f32::NAN;
        assert!(write_frame(&dir.0.join("out.png"), &f, &OutputOptions::default()).is_err());
        assert!(write_frame(&dir.0.join("out.exr"), &f, &OutputOptions::default()).is_err());
        assert!(dir.entries().is_empty());
    }

    /// Asserts that writing `target` is refused as "not a regular file", naming it and what it
    /// is, before and in the writer, by both strategies, and that nothing else appears.
    fn assert_refused(dir: &TempDir, target: &Path, what: &str) {
        let before = dir.entries();
        let err = crate::check_output(target).unwrap_err();
        assert!(matches!(err, ImageError::NotRegular { .. }), "{err:?}");
        let text = err.to_string();
        assert!(text.contains(&format!("`{}`", target.display())), "{text}");
        assert!(text.contains(what), "{text}");
        let err = write_frame(target, &frame(), &OutputOptions::default()).unwrap_err();
        assert!(matches!(err, ImageError::NotRegular { .. }), "{err:?}");
        for s in BOTH {
            let err = write(s, target, b"x").unwrap_err();
            assert!(matches!(err, ImageError::NotRegular { .. }), "{err:?}");
        }
        assert_eq!(dir.entries(), before);
    }

    #[test]
    fn a_directory_at_the_target_is_refused() {
        let dir = TempDir::new("isdir");
        let target = dir.0.join("out.png");
        fs::create_dir(&target).unwrap();
        fs::write(target.join("keep"), b"x").unwrap();
        assert_refused(&dir, &target, "a directory");
        assert_eq!(fs::read(target.join("keep")).unwrap(), b"x");
    }

    #[cfg(unix)]
    #[test]
    fn fifos_devices_sockets_and_links_at_the_target_are_refused() {
        use std::os::unix::fs::symlink;
        let dir = TempDir::new("special");
        // A FIFO: refused without opening it (opening would block: no reader).
        let fifo = dir.0.join("fifo.png");
        let made = std::process::Command::new("mkfifo").arg(&fifo).status();
        assert!(made.is_ok_and(|s| s.success()), "mkfifo");
        assert_refused(&dir, &fifo, "a named pipe (FIFO)");
        // A device: /dev/null itself, and a link to it in the folder.
        let null = Path::new("/dev/null");
        let err = crate::check_output(&PathBuf::from("/dev/null.png")).map(|_| ());
        assert!(err.is_ok() || matches!(err, Err(ImageError::Io { .. })));
        let err = check_target(null).unwrap_err();
        assert!(err.to_string().contains("a character device"), "{err}");
        let link = dir.0.join("null.png");
        symlink(null, &link).unwrap();
        assert_refused(&dir, &link, "a symbolic link to `/dev/null`");
        // A socket.
        let sock = dir.0.join("sock.png");
        let _listener = std::os::unix::net::UnixListener::bind(&sock).unwrap();
        assert_refused(&dir, &sock, "a socket");
        // A link to a regular file outside: refused, and the file is untouched.
        let outside = TempDir::new("victim");
        let victim = outside.0.join("passwd");
        fs::write(&victim, b"root:x:0:0").unwrap();
        let link = dir.0.join("passwd.png");
        symlink(&victim, &link).unwrap();
        assert_refused(&dir, &link, "a symbolic link to");
        assert_eq!(fs::read(&victim).unwrap(), b"root:x:0:0");
        // A dangling link: refused, and its target is not created.
        let dangling = dir.0.join("dangling.png");
        symlink(outside.0.join("created"), &dangling).unwrap();
        assert_refused(&dir, &dangling, "a symbolic link to");
        assert!(!outside.0.join("created").exists());
    }

    #[test]
    fn temp_names_are_unpredictable_bounded_and_recognised() {
        let target = OsStr::new("out.png");
        let names: std::collections::BTreeSet<OsString> =
            (0..2000).map(|_| temp_name(target)).collect();
        assert_eq!(names.len(), 2000, "two draws gave the same name");
        let pid = std::process::id();
        for n in &names {
            let s = n.to_str().unwrap();
            let prefix = format!(".out.png.{pid}-");
            assert!(s.starts_with(&prefix) && s.ends_with(TEMP_SUFFIX), "{s}");
            let random = &s[prefix.len()..s.len() - TEMP_SUFFIX.len()];
            assert_eq!(random.len(), RANDOM_DIGITS, "{s}");
            assert!(random.bytes().all(|b| b.is_ascii_hexdigit()), "{s}");
            assert_eq!(temp_name_pid(n), Some(pid));
        }
        // Not a counter: the random parts of successive names share no long common prefix
        // and differ in about half their bits (a counter would differ in one or two).
        let randoms: Vec<u64> = (0..64)
            .map(|_| {
                let n = temp_name(target).into_string().unwrap();
                let end = n.len() - TEMP_SUFFIX.len();
                u64::from_str_radix(&n[end - RANDOM_DIGITS..end], 16).unwrap()
            })
            .collect();
        let flipped: u32 = randoms.windows(2).map(|w| (w[0] ^ w[1]).count_ones()).sum();
        let mean = f64::from(flipped) / 63.0;
        assert!((20.0..44.0).contains(&mean), "mean bits flipped {mean}");
        // Long names: the temporary stays within NAME_MAX, cut at a character boundary.
        for long in [
            "a".repeat(244),
            "a".repeat(255),
            "é".repeat(122),
            "€".repeat(85),
        ] {
            let n = temp_name(OsStr::new(&long));
            assert!(n.len() <= NAME_MAX, "{} bytes", n.len());
            let s = n.to_str().expect("cut at a character boundary");
            assert_eq!(temp_name_pid(&n), Some(pid), "{s}");
        }
        // Names that are not this writer's temporaries.
        for other in [
            ".contact-sheet.png.tmp",
            ".out.png.tmp-12-0",
            "out.png",
            ".out.png.12-0123456789abcdeg.soltex-tmp",
            ".out.png.-0123456789abcdef.soltex-tmp",
            ".out.png.12_0123456789abcdef.soltex-tmp",
            ".12-0123456789abcdef.soltex-tmp",
        ] {
            assert_eq!(temp_name_pid(OsStr::new(other)), None, "{other}");
        }
        assert_eq!(
            temp_name_pid(OsStr::new(".x.77-0123456789abcdef.soltex-tmp")),
            Some(77)
        );
    }

    #[test]
    fn a_244_byte_output_name_works() {
        let dir = TempDir::new("long");
        for (i, s) in BOTH.iter().enumerate() {
            let name = format!("{}{i}.png", "n".repeat(239));
            assert_eq!(name.len(), 244);
            let p = dir.0.join(&name);
            write(*s, &p, b"one").unwrap();
            write(*s, &p, b"two").unwrap();
            assert_eq!(fs::read(&p).unwrap(), b"two");
        }
        let name = format!("{}.png", "m".repeat(240));
        write_frame(&dir.0.join(&name), &frame(), &OutputOptions::default()).unwrap();
        assert_eq!(dir.entries().len(), 3, "{:?}", dir.entries());
    }

    /// A symlink planted at each temporary name the writer draws is never followed: the
    /// writer sees the name taken, draws another, and the link and its target stay as they
    /// were. (Real names are random; here the generator hands out the planted names first.)
    #[cfg(unix)]
    #[test]
    fn planted_symlinks_at_temporary_names_are_never_followed() {
        use std::os::unix::fs::symlink;
        for s in BOTH {
            let dir = TempDir::new("planted");
            let outside = TempDir::new("planted-victim");
            let victim = outside.0.join("victim");
            fs::write(&victim, b"precious").unwrap();
            let target = dir.0.join("out.png");
            fs::write(&target, b"old").unwrap();
            let planted: Vec<OsString> = (0..3).map(|_| temp_name(OsStr::new("out.png"))).collect();
            symlink(&victim, dir.0.join(&planted[0])).unwrap();
            symlink(outside.0.join("new"), dir.0.join(&planted[1])).unwrap();
            symlink("/dev/null", dir.0.join(&planted[2])).unwrap();
            let mut queue = planted.clone();
            queue.reverse();
            let registry = Registry::new();
            let mut drawn = 0;
            write_with(&registry, &target, b"new bytes", s, &mut || {
                drawn += 1;
                queue
                    .pop()
                    .unwrap_or_else(|| temp_name(OsStr::new("out.png")))
            })
            .unwrap();
            assert_eq!(
                drawn, 4,
                "{s:?}: every planted name was tried, then a fresh one"
            );
            assert_eq!(fs::read(&target).unwrap(), b"new bytes");
            assert_eq!(fs::read(&victim).unwrap(), b"precious", "{s:?}");
            assert!(!outside.0.join("new").exists(), "{s:?}");
            for p in &planted {
                let meta = fs::symlink_metadata(dir.0.join(p)).unwrap();
                assert!(
                    meta.file_type().is_symlink(),
                    "{s:?}: a planted link was replaced"
                );
            }
            assert_eq!(dir.entries().len(), 4, "{:?}", dir.entries());
            assert!(registry.lock().names.is_empty());
            // A link at the old fixed temporary name of the contact sheet is left alone too.
            let old = dir.0.join(".contact-sheet.png.tmp");
            symlink(&victim, &old).unwrap();
            write(s, &dir.0.join("contact-sheet.png"), b"sheet").unwrap();
            assert_eq!(fs::read(&victim).unwrap(), b"precious");
            assert!(fs::symlink_metadata(&old).unwrap().file_type().is_symlink());
        }
    }

    #[test]
    fn concurrent_writers_into_one_folder() {
        let dir = TempDir::new("concurrent");
        let payload = |w: usize| vec![b'a' + w as u8; 100_000 + w];
        std::thread::scope(|scope| {
            for w in 0..8 {
                let dir = &dir.0;
                scope.spawn(move || {
                    let s = BOTH[w % 2];
                    for i in 0..20 {
                        // Everyone writes the shared name, and one of their own.
                        write(s, &dir.join("shared.png"), &payload(w)).unwrap();
                        write(s, &dir.join(format!("own-{w}.png")), &payload(w)).unwrap();
                        if i % 5 == 0 {
                            write_atomic(&dir.join("global.png"), &payload(w)).unwrap();
                        }
                    }
                });
            }
        });
        let mut want: Vec<String> = (0..8).map(|w| format!("own-{w}.png")).collect();
        want.extend(["global.png".to_string(), "shared.png".to_string()]);
        want.sort();
        assert_eq!(dir.entries(), want);
        for name in ["shared.png", "global.png"] {
            let got = fs::read(dir.0.join(name)).unwrap();
            assert!(
                (0..8).any(|w| got == payload(w)),
                "{name} is not one writer's complete bytes"
            );
        }
        for w in 0..8 {
            assert_eq!(
                fs::read(dir.0.join(format!("own-{w}.png"))).unwrap(),
                payload(w)
            );
        }
    }

    /// The pid of a process that has exited.
    #[cfg(unix)]
    fn dead_pid() -> u32 {
        let mut child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        child.wait().unwrap();
        assert!(!imp::process_exists(pid));
        pid
    }

    /// After a simulated crash (temporaries of dead and live processes left in the folder),
    /// the next write removes exactly the dead ones' regular files; an anonymous file that
    /// was never named leaves nothing at all.
    #[cfg(unix)]
    #[test]
    fn after_a_crash_nothing_partial_remains() {
        use std::os::unix::fs::symlink;
        let dir = TempDir::new("crash");
        let dead = dead_pid();
        let stale = temp_name_from(OsStr::new("out.png"), dead, &random_hex());
        fs::write(dir.0.join(&stale), b"half a PNG").unwrap();
        // A live process's temporary (pid 1 always exists), a dead one's link, other files.
        let alive = temp_name_from(OsStr::new("out.png"), 1, &random_hex());
        fs::write(dir.0.join(&alive), b"in progress").unwrap();
        let link = temp_name_from(OsStr::new("x.png"), dead, &random_hex());
        let outside = TempDir::new("crash-victim");
        fs::write(outside.0.join("v"), b"v").unwrap();
        symlink(outside.0.join("v"), dir.0.join(&link)).unwrap();
        fs::write(dir.0.join(".out.png.tmp-1-0"), b"not ours").unwrap();
        // The next write sweeps the folder (once per process and folder).
        write_atomic(&dir.0.join("out.png"), b"complete").unwrap();
        let mut want = vec![
            ".out.png.tmp-1-0".to_string(),
            alive.to_string_lossy().into_owned(),
            link.to_string_lossy().into_owned(),
            "out.png".to_string(),
        ];
        want.sort();
        assert_eq!(dir.entries(), want);
        assert_eq!(fs::read(outside.0.join("v")).unwrap(), b"v");
        assert_eq!(remove_stale_temporaries(&dir.0), 0);
        // Our own pid's temporaries are never swept (they may be live).
        let own = temp_name(OsStr::new("out.png"));
        fs::write(dir.0.join(&own), b"mine").unwrap();
        assert_eq!(remove_stale_temporaries(&dir.0), 0);
        // Killed while writing an anonymous file: it had no name, nothing remains.
        #[cfg(target_os = "linux")]
        {
            use std::io::Write;
            let d2 = TempDir::new("crash-anon");
            let fd = rustix::fs::openat(
                rustix::fs::CWD,
                &d2.0,
                rustix::fs::OFlags::TMPFILE | rustix::fs::OFlags::WRONLY,
                rustix::fs::Mode::from_raw_mode(0o600),
            );
            if let Ok(fd) = fd {
                let mut f = fs::File::from(fd);
                f.write_all(b"half").unwrap();
                drop(f);
                assert!(d2.entries().is_empty());
            }
        }
    }

    #[test]
    fn abandon_removes_live_temporaries_and_stops_later_writes() {
        let dir = TempDir::new("abandon");
        let registry = Registry::new();
        let live = dir.0.join(temp_name(OsStr::new("a.png")));
        fs::write(&live, b"partial").unwrap();
        registry.lock().names.push(live.clone());
        assert_eq!(registry.abandon(), 1);
        assert!(!live.exists());
        for s in BOTH {
            let p = dir.0.join("a.png");
            let err = write_with(&registry, &p, b"x", s, &mut || {
                temp_name(OsStr::new("a.png"))
            })
            .unwrap_err();
            assert!(matches!(err, ImageError::Interrupted { .. }), "{err:?}");
            assert!(err.to_string().contains("a.png"), "{err}");
        }
        // Abandoned while a name is being drawn (a signal mid-write): nothing is published.
        for s in BOTH {
            let registry = Registry::new();
            let p = dir.0.join("b.png");
            fs::write(&p, b"old").unwrap();
            let err = write_with(&registry, &p, b"new", s, &mut || {
                registry.abandon();
                temp_name(OsStr::new("b.png"))
            })
            .unwrap_err();
            assert!(matches!(err, ImageError::Interrupted { .. }), "{err:?}");
            assert_eq!(fs::read(&p).unwrap(), b"old");
        }
        assert_eq!(dir.entries(), vec!["b.png"]);
    }

    #[cfg(unix)]
    #[test]
    fn unwritable_directory_is_named_and_nothing_is_written() {
        use std::os::unix::fs::PermissionsExt;
        let dir = TempDir::new("ro");
        let ro = dir.0.join("ro");
        fs::create_dir(&ro).unwrap();
        fs::set_permissions(&ro, fs::Permissions::from_mode(0o555)).unwrap();
        // Root ignores permissions: then the write succeeds and there is nothing to test.
        let probe = ro.join(".probe");
        if fs::write(&probe, b"").is_ok() {
            let _ = fs::remove_file(&probe);
            fs::set_permissions(&ro, fs::Permissions::from_mode(0o755)).unwrap();
            eprintln!("skipped: running with permission to write a read-only directory");
            return;
        }
        let err =
            write_frame(&ro.join("out.png"), &frame(), &OutputOptions::default()).unwrap_err();
        fs::set_permissions(&ro, fs::Permissions::from_mode(0o755)).unwrap();
        assert!(matches!(err, ImageError::Io { .. }), "{err:?}");
        assert!(err.to_string().contains("ro"), "{err}");
        assert_eq!(fs::read_dir(&ro).unwrap().count(), 0);
    }

    /// A directory nobody may create files in, even root: /proc on Linux.
    #[cfg(target_os = "linux")]
    #[test]
    fn directory_refusing_files_is_named() {
        let target = Path::new("/proc/soltex-image-test.png");
        if !Path::new("/proc").is_dir() {
            return;
        }
        for s in BOTH {
            let err = write(s, target, b"x").unwrap_err();
            assert!(matches!(err, ImageError::Io { .. }), "{err:?}");
            assert!(err.to_string().contains("`/proc`"), "{err}");
            assert!(!target.exists());
        }
    }
}
