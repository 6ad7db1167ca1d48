//! File watching for `soltex serve`: the folders of the scene and of every module it `uses`
//! are watched (`notify`; a folder, not the file, so that an editor that saves by writing a new
//! file and renaming it over the old one is seen too), and a change of one of those files
//! bumps a version number that the page's event streams wait on ([`Events`]). Files are only
//! ever added to the watched set: while a scene is broken its modules stay watched.

use notify::{RecursiveMode, Watcher as _};
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// A version number bumped on every change, and a way to wait for the next one.
#[derive(Default)]
pub struct Events {
    version: Mutex<u64>,
    changed: Condvar,
}

impl Events {
    pub fn version(&self) -> u64 {
        *self.version.lock().unwrap_or_else(|e| e.into_inner())
    }

    fn bump(&self) {
        *self.version.lock().unwrap_or_else(|e| e.into_inner()) += 1;
        self.changed.notify_all();
    }

    /// Waits until the version is past `seen`, and returns it.
    pub fn wait_change(&self, seen: u64) -> u64 {
        let mut v = self.version.lock().unwrap_or_else(|e| e.into_inner());
        while *v == seen {
            v = self.changed.wait(v).unwrap_or_else(|e| e.into_inner());
        }
        *v
    }

    /// As [`Events::wait_change`], giving up after `timeout` (then it returns `seen`).
    pub fn wait_change_timeout(&self, seen: u64, timeout: Duration) -> u64 {
        let v = self.version.lock().unwrap_or_else(|e| e.into_inner());
        let (v, _) = self
            .changed
            .wait_timeout_while(v, timeout, |v| *v == seen)
            .unwrap_or_else(|e| e.into_inner());
        *v
    }
}

/// The watched files and the OS watcher (`None` when it could not be started: the page then
/// only re-renders on its own requests, and a note said so).
pub struct Watcher {
    files: Arc<Mutex<HashSet<PathBuf>>>,
    dirs: Mutex<HashSet<PathBuf>>,
    inner: Mutex<Option<notify::RecommendedWatcher>>,
}

/// An absolute, symlink-free form of `p` when it exists (else `p` made absolute).
fn canonical(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| std::path::absolute(p).unwrap_or(p.to_path_buf()))
}

/// Starts watching (nothing yet: see [`Watcher::watch`]); each change to a watched file bumps
/// `events`, a burst of events within 30 ms counting once.
pub fn start(events: Arc<Events>) -> Watcher {
    let files: Arc<Mutex<HashSet<PathBuf>>> = Arc::default();
    let seen = files.clone();
    let handler = move |event: notify::Result<notify::Event>| {
        let Ok(event) = event else { return };
        if matches!(event.kind, notify::EventKind::Access(_)) {
            return;
        }
        let hit = {
            let files = seen.lock().unwrap_or_else(|e| e.into_inner());
            event
                .paths
                .iter()
                .any(|p| files.contains(&canonical(p)) || files.contains(p))
        };
        if hit {
            std::thread::sleep(Duration::from_millis(30));
            events.bump();
        }
    };
    let inner = match notify::recommended_watcher(handler) {
        Ok(w) => Some(w),
        Err(e) => {
            crate::stop::note(format_args!(
                "note: cannot watch files ({e}): reload the page after an edit"
            ));
            None
        }
    };
    Watcher {
        files,
        dirs: Mutex::default(),
        inner: Mutex::new(inner),
    }
}

impl Watcher {
    /// Adds `files` (and their folders) to what is watched.
    pub fn watch(&self, files: &[PathBuf]) {
        let mut inner = self.inner.lock().unwrap_or_else(|e| e.into_inner());
        let Some(w) = inner.as_mut() else { return };
        let mut dirs = self.dirs.lock().unwrap_or_else(|e| e.into_inner());
        for f in files {
            let f = canonical(f);
            let dir = f.parent().map(Path::to_path_buf).unwrap_or_default();
            self.files
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .insert(f);
            if !dir.as_os_str().is_empty()
                && !dirs.contains(&dir)
                && w.watch(&dir, RecursiveMode::NonRecursive).is_ok()
            {
                dirs.insert(dir);
            }
        }
    }
}
