//! What a scene may read (issue #12, "Reads"). A scene is untrusted input: its `uses`, its
//! `load` calls and everything a model pulls in (glTF buffers) go through one [`Sandbox`],
//! which owns the rules and the one safe way to read a file. Refusals are data
//! ([`Refusal`]) so that the script crate turns them into located diagnostics.
//!
//! The rules, checked in this order **before a file is opened**:
//! 1. the path is resolved with `canonicalize` (which follows `..` and symlinks without
//!    opening anything); a path that does not resolve is an I/O error (not found);
//! 2. what it resolves to must be a **regular file** (`metadata`, which does not open either):
//!    a directory, FIFO, character or block device or socket is refused — so a FIFO never
//!    blocks and `/dev/zero` is never read;
//! 3. it must not be in a pseudo file system (`/proc`, `/sys`, `/dev`), even below a root
//!    (their "regular" files have no honest size: `/proc/self/environ` says 0 bytes);
//! 4. it must be **below one of the roots** (compared canonical path to canonical root): the
//!    scene's folder, the `--lib` folders, the built-in module folder and each
//!    `--allow-read DIR`. A root that does not exist is dropped (nothing can be below it);
//! 5. it must be at most the caller's size limit (from `metadata`).
//!
//! Then [`Sandbox::read`] opens the canonical path with `O_NONBLOCK | O_NOFOLLOW | O_NOCTTY`,
//! `fstat`s the handle (still a regular file, the same device and inode as was checked — a
//! file swapped for a symlink or a FIFO after the check is refused —, not on a pseudo file
//! system, size within the limit) and reads at most limit + 1 bytes (a file that grows past
//! the limit while it is read is refused too).
//!
//! [`read_regular`] is the same read without the roots, for the scene named on the command
//! line (allowed wherever it is, but it must be a regular file within [`MAX_SOURCE_BYTES`]).
//!
//! Errors keep two kinds apart: a [`ReadError::Refused`] is the scene's fault (exit 2, located
//! at the `uses`/`load` that asked), a [`ReadError::Io`] is a file that is allowed but cannot be
//! read (exit 1). Unix only (the project's platforms).

use std::fmt;
use std::fs::{File, Metadata};
use std::io::Read;
use std::os::unix::fs::{FileTypeExt, MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// The largest scene or module source read (16 MiB): the scene named on the command line and
/// every module it `uses`.
pub const MAX_SOURCE_BYTES: u64 = 16 << 20;

/// The largest model read (512 MiB), counting the model file and all its glTF buffers
/// together: more than the mesh crate's triangle limit (2^22 triangles) can use.
pub const MAX_MODEL_BYTES: u64 = 512 << 20;

/// Folders never read from, whatever the roots: pseudo file systems.
const PSEUDO: [&str; 3] = ["/proc", "/sys", "/dev"];

/// What a refused path turned out to be, when it is not a regular file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FileKind {
    Directory,
    Fifo,
    CharDevice,
    BlockDevice,
    Socket,
    /// Anything else that is not a regular file.
    Other,
}

impl FileKind {
    fn of(meta: &Metadata) -> Option<FileKind> {
        let t = meta.file_type();
        if t.is_file() {
            None
        } else if t.is_dir() {
            Some(FileKind::Directory)
        } else if t.is_fifo() {
            Some(FileKind::Fifo)
        } else if t.is_char_device() {
            Some(FileKind::CharDevice)
        } else if t.is_block_device() {
            Some(FileKind::BlockDevice)
        } else if t.is_socket() {
            Some(FileKind::Socket)
        } else {
            Some(FileKind::Other)
        }
    }
}

impl fmt::Display for FileKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FileKind::Directory => "a directory",
            FileKind::Fifo => "a FIFO (named pipe)",
            FileKind::CharDevice => "a character device",
            FileKind::BlockDevice => "a block device",
            FileKind::Socket => "a socket",
            FileKind::Other => "a special file",
        })
    }
}

/// Why the sandbox refused a path (the rule it broke).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Refusal {
    /// It resolves to a place below none of the roots. `resolved` is the canonical path when
    /// a symlink led there (it differs from the path with `..` folded), else `None`.
    Outside { resolved: Option<PathBuf> },
    /// It is not a regular file.
    NotRegular(FileKind),
    /// It is in a pseudo file system (`/proc`, `/sys`, `/dev`).
    Pseudo { resolved: PathBuf },
    /// It is larger than the limit (`size` is at least the limit + 1 when it grew while read).
    TooLarge { size: u64, limit: u64 },
    /// It was replaced (by a symlink, or by another file) between the check and the open.
    Changed,
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Refusal::Outside { resolved: None } => {
                write!(f, "it is outside the folders this scene may read")
            }
            Refusal::Outside { resolved: Some(r) } => write!(
                f,
                "it leads to '{}', outside the folders this scene may read",
                r.display()
            ),
            Refusal::NotRegular(kind) => write!(f, "it is {kind}, not a regular file"),
            Refusal::Pseudo { resolved } => {
                // Named by its top folder only: the rest (`/proc/1234/…`) varies run to run.
                let top = PSEUDO
                    .iter()
                    .find(|p| resolved.starts_with(p))
                    .copied()
                    .unwrap_or("a pseudo file system");
                write!(f, "it is in {top}, a pseudo file system no scene may read")
            }
            Refusal::TooLarge { size, limit } => write!(
                f,
                "it is {size} bytes, more than the limit of {} ({limit} bytes)",
                human(*limit)
            ),
            Refusal::Changed => write!(f, "it was replaced while it was being opened"),
        }
    }
}

/// `16 MiB` for a whole number of MiB, else bytes.
fn human(bytes: u64) -> String {
    if bytes >= 1 << 20 && bytes.is_multiple_of(1 << 20) {
        format!("{} MiB", bytes >> 20)
    } else {
        format!("{bytes} bytes")
    }
}

/// A failed read: refused by a rule, or allowed but unreadable.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ReadError {
    /// The path broke a rule (a scene error). `path` is the path as asked for.
    Refused { path: PathBuf, why: Refusal },
    /// The file is allowed but could not be resolved, opened or read (an I/O error).
    Io {
        path: PathBuf,
        message: String,
        /// The path does not exist (or a component of it does not).
        not_found: bool,
    },
}

impl ReadError {
    fn io(path: &Path, e: &std::io::Error) -> ReadError {
        ReadError::Io {
            path: path.to_path_buf(),
            message: e.to_string(),
            not_found: e.kind() == std::io::ErrorKind::NotFound,
        }
    }

    fn refused(path: &Path, why: Refusal) -> ReadError {
        ReadError::Refused {
            path: path.to_path_buf(),
            why,
        }
    }

    /// The path as asked for.
    pub fn path(&self) -> &Path {
        match self {
            ReadError::Refused { path, .. } | ReadError::Io { path, .. } => path,
        }
    }

    /// Why it failed, without the path: the rule broken or the operating system's words.
    pub fn reason(&self) -> String {
        match self {
            ReadError::Refused { why, .. } => why.to_string(),
            ReadError::Io { message, .. } => message.clone(),
        }
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "cannot read '{}': {}",
            self.path().display(),
            self.reason()
        )
    }
}

impl std::error::Error for ReadError {}

/// A folder a scene may read below: as it was given (for messages) and canonical (for the
/// check).
#[derive(Clone, Debug, PartialEq, Eq)]
struct Root {
    given: PathBuf,
    canonical: PathBuf,
    /// `given` made absolute and without `..`, without following symlinks.
    lexical: PathBuf,
}

/// A path that passed the rules (1–4): its canonical form and what `metadata` said of it.
#[derive(Clone, Debug)]
pub struct Checked {
    /// The canonical path (no `..`, no symlinks).
    pub canonical: PathBuf,
    /// The path as asked for.
    pub path: PathBuf,
    meta: Metadata,
}

impl Checked {
    /// The file's size when it was checked.
    pub fn len(&self) -> u64 {
        self.meta.len()
    }

    pub fn is_empty(&self) -> bool {
        self.meta.len() == 0
    }
}

/// The folders a scene may read below, and the one way it reads.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Sandbox {
    roots: Vec<Root>,
}

impl Sandbox {
    /// A sandbox over `roots` (canonicalised now; one that does not resolve to a directory is
    /// dropped, since nothing can be below it). No roots: nothing may be read.
    pub fn new<I, P>(roots: I) -> Sandbox
    where
        I: IntoIterator<Item = P>,
        P: AsRef<Path>,
    {
        let mut out: Vec<Root> = Vec::new();
        for r in roots {
            let given = r.as_ref();
            let Ok(canonical) = given.canonicalize() else {
                continue;
            };
            if !canonical.is_dir() || out.iter().any(|o| o.canonical == canonical) {
                continue;
            }
            out.push(Root {
                given: given.to_path_buf(),
                lexical: lexical(given),
                canonical,
            });
        }
        Sandbox { roots: out }
    }

    /// The canonical roots.
    pub fn roots(&self) -> impl Iterator<Item = &Path> {
        self.roots.iter().map(|r| r.canonical.as_path())
    }

    /// The roots as they were given, for messages: `'.', 'lib', '/opt/soltex/shaders-cpu'`.
    pub fn describe_roots(&self) -> String {
        if self.roots.is_empty() {
            return "none".to_string();
        }
        self.roots
            .iter()
            .map(|r| format!("'{}'", r.given.display()))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// The rule a refusal broke and how to widen the sandbox, for a diagnostic's note.
    pub fn rule(&self, why: &Refusal) -> String {
        match why {
            Refusal::Outside { .. } => format!(
                "a scene may read only files below its own folder, the --lib folders and the \
                 built-in module folder (here: {}); `--allow-read DIR` adds a folder",
                self.describe_roots()
            ),
            Refusal::NotRegular(_) | Refusal::Changed => {
                "a scene may read only regular files (never a directory, FIFO, device or socket)"
                    .to_string()
            }
            Refusal::Pseudo { .. } => format!(
                "a scene never reads {}, not even with `--allow-read`",
                PSEUDO.join(", ")
            ),
            Refusal::TooLarge { .. } => format!(
                "a scene or module source may be at most {}, a model with its buffers at most {}",
                human(MAX_SOURCE_BYTES),
                human(MAX_MODEL_BYTES)
            ),
        }
    }

    /// Rules 1–4 for `path` (relative paths are relative to the current directory, so
    /// callers join them to the including file's folder first). Opens nothing.
    ///
    /// A path that does not resolve but is outside every root even lexically (`..` folded,
    /// no symlinks followed) is refused as outside rather than reported missing, so that a
    /// scene cannot probe which files exist outside its sandbox.
    pub fn check(&self, path: &Path) -> Result<Checked, ReadError> {
        let canonical = path.canonicalize().map_err(|e| {
            let lex = lexical(path);
            if self
                .roots
                .iter()
                .any(|r| lex.starts_with(&r.lexical) || lex.starts_with(&r.canonical))
            {
                ReadError::io(path, &e)
            } else {
                ReadError::refused(path, Refusal::Outside { resolved: None })
            }
        })?;
        let meta = std::fs::metadata(&canonical).map_err(|e| ReadError::io(path, &e))?;
        if let Some(kind) = FileKind::of(&meta) {
            return Err(ReadError::refused(path, Refusal::NotRegular(kind)));
        }
        if is_pseudo_path(&canonical) {
            return Err(ReadError::refused(
                path,
                Refusal::Pseudo {
                    resolved: canonical,
                },
            ));
        }
        if !self
            .roots
            .iter()
            .any(|r| canonical.starts_with(&r.canonical))
        {
            // Where it leads is said only when a symlink took it there: a `..` climb to a
            // file that exists must read like one to a file that does not.
            let resolved = (lexical(path) != canonical).then(|| canonical.clone());
            return Err(ReadError::refused(path, Refusal::Outside { resolved }));
        }
        Ok(Checked {
            canonical,
            path: path.to_path_buf(),
            meta,
        })
    }

    /// Checks `path` and reads it whole, at most `limit` bytes.
    pub fn read(&self, path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
        let c = self.check(path)?;
        read_checked(&c, limit)
    }
}

/// Reads a file that passed [`Sandbox::check`], at most `limit` bytes (rule 5 and the checks
/// on the open handle).
pub fn read_checked(c: &Checked, limit: u64) -> Result<Vec<u8>, ReadError> {
    read_opened(&c.path, &c.canonical, &c.meta, limit, true)
}

/// Reads the file at `path` wherever it is (no roots: for the scene named on the command
/// line), at most `limit` bytes; it must be a regular file, checked before it is opened.
pub fn read_regular(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    let meta = std::fs::metadata(path).map_err(|e| ReadError::io(path, &e))?;
    if let Some(kind) = FileKind::of(&meta) {
        return Err(ReadError::refused(path, Refusal::NotRegular(kind)));
    }
    read_opened(path, path, &meta, limit, false)
}

/// `path` made absolute (against the current directory) with `.` and `..` folded, without
/// touching the file system.
fn lexical(path: &Path) -> PathBuf {
    use std::path::Component;
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    let mut out = PathBuf::new();
    for c in abs.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

fn is_pseudo_path(canonical: &Path) -> bool {
    PSEUDO.iter().any(|p| canonical.starts_with(p))
}

/// Whether the open file is on a pseudo file system (procfs, sysfs, debugfs, …).
#[cfg(target_os = "linux")]
// The magic numbers' and `f_type`'s types differ between Linux targets: the casts are needed
// on some of them.
#[allow(clippy::unnecessary_cast)]
fn on_pseudo_fs(file: &File) -> bool {
    use std::os::fd::AsRawFd;
    // SAFETY: `statfs` is plain old data for which all-zero is a valid value; `fstatfs` only
    // writes into it and the descriptor is open for the duration of the call.
    let mut st: libc::statfs = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::fstatfs(file.as_raw_fd(), &mut st) };
    if r != 0 {
        return false;
    }
    let t = st.f_type as i64;
    [
        libc::PROC_SUPER_MAGIC as i64,
        libc::SYSFS_MAGIC as i64,
        libc::DEBUGFS_MAGIC as i64,
        libc::TRACEFS_MAGIC as i64,
        libc::SECURITYFS_MAGIC as i64,
        libc::CGROUP_SUPER_MAGIC as i64,
        libc::CGROUP2_SUPER_MAGIC as i64,
        libc::DEVPTS_SUPER_MAGIC as i64,
    ]
    .contains(&t)
}

#[cfg(not(target_os = "linux"))]
fn on_pseudo_fs(_file: &File) -> bool {
    false
}

/// Opens `open_at` without blocking (and, when `no_follow`, without following a final
/// symlink), re-checks the handle against `before` and reads at most `limit` bytes.
fn read_opened(
    path: &Path,
    open_at: &Path,
    before: &Metadata,
    limit: u64,
    no_follow: bool,
) -> Result<Vec<u8>, ReadError> {
    if before.len() > limit {
        return Err(ReadError::refused(
            path,
            Refusal::TooLarge {
                size: before.len(),
                limit,
            },
        ));
    }
    let mut flags = libc::O_NONBLOCK | libc::O_NOCTTY | libc::O_CLOEXEC;
    if no_follow {
        flags |= libc::O_NOFOLLOW;
    }
    let file = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(flags)
        .open(open_at)
        .map_err(|e| {
            if no_follow && e.raw_os_error() == Some(libc::ELOOP) {
                // The canonical path's last component became a symlink after the check.
                ReadError::refused(path, Refusal::Changed)
            } else {
                ReadError::io(path, &e)
            }
        })?;
    let now = file.metadata().map_err(|e| ReadError::io(path, &e))?;
    if let Some(kind) = FileKind::of(&now) {
        return Err(ReadError::refused(path, Refusal::NotRegular(kind)));
    }
    if (now.dev(), now.ino()) != (before.dev(), before.ino()) {
        return Err(ReadError::refused(path, Refusal::Changed));
    }
    if on_pseudo_fs(&file) {
        return Err(ReadError::refused(
            path,
            Refusal::Pseudo {
                resolved: open_at.to_path_buf(),
            },
        ));
    }
    if now.len() > limit {
        return Err(ReadError::refused(
            path,
            Refusal::TooLarge {
                size: now.len(),
                limit,
            },
        ));
    }
    let mut bytes = Vec::with_capacity(usize::try_from(now.len()).unwrap_or(0));
    file.take(limit.saturating_add(1))
        .read_to_end(&mut bytes)
        .map_err(|e| ReadError::io(path, &e))?;
    if bytes.len() as u64 > limit {
        return Err(ReadError::refused(
            path,
            Refusal::TooLarge {
                size: bytes.len() as u64,
                limit,
            },
        ));
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests;
