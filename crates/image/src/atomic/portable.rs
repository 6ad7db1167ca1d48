//! The writer elsewhere: a named temporary created exclusively, written, synced and renamed
//! over the target.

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
