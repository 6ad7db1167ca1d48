//! The writer on Unix: an anonymous `O_TMPFILE` file named by `linkat` (straight at the
//! target, or at a temporary renamed over it), else the named-temporary fallback.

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
        Err(Errno::ACCESS) => rfs::openat(rfs::CWD, job.dir, flags | OFlags::PATH, Mode::empty()),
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
    let flags = OFlags::CREATE | OFlags::EXCL | OFlags::NOFOLLOW | OFlags::WRONLY | OFlags::CLOEXEC;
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
fn rename_into_place(job: &Job, dirfd: &OwnedFd, tmp: &std::ffi::OsStr) -> Result<(), ImageError> {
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
