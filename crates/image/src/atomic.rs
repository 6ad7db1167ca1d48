//! Atomic file writes: bytes go to a temporary file beside the target, which is then renamed
//! over it; any failure removes the temporary file. Knows nothing about image formats.

use crate::ImageError;
use std::fs::{self, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The directory `path` will be written into (`.` for a bare file name).
pub fn parent_dir(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// Fails with [`ImageError::MissingDirectory`] naming the directory when `path`'s directory
/// does not exist or is not a directory.
pub fn check_directory(path: &Path) -> Result<(), ImageError> {
    let dir = parent_dir(path);
    if dir.is_dir() {
        Ok(())
    } else {
        Err(ImageError::MissingDirectory { dir })
    }
}

/// The temporary name used while writing `path`: `.<name>.tmp-<pid>-<n>` in the same
/// directory (same file system, so the rename is atomic; the counter keeps two writes of one
/// process apart).
fn temp_path(path: &Path) -> PathBuf {
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let name = path
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    parent_dir(path).join(format!(".{name}.tmp-{}-{n}", std::process::id()))
}

/// Writes `bytes` to `path` atomically: a temporary file in the same directory is written,
/// flushed to disk and renamed over `path`. On failure the temporary file is removed and
/// `path` is left as it was; the error names the file or directory at fault.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ImageError> {
    check_directory(path)?;
    let tmp = temp_path(path);
    let result = write_then_rename(&tmp, path, bytes);
    if result.is_err() {
        // Best effort: the temporary may not exist if creating it failed.
        let _ = fs::remove_file(&tmp);
    }
    result
}

fn io(action: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> ImageError {
    let path = path.to_path_buf();
    move |source| ImageError::Io {
        action,
        path,
        source,
    }
}

fn write_then_rename(tmp: &Path, path: &Path, bytes: &[u8]) -> Result<(), ImageError> {
    // The error for a failed create names the directory: that is where the fault lies
    // (no permission, read-only file system), not the temporary name the user never chose.
    let mut file = OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(tmp)
        .map_err(io("create a file in", &parent_dir(path)))?;
    file.write_all(bytes).map_err(io("write", path))?;
    file.sync_all().map_err(io("write", path))?;
    drop(file);
    fs::rename(tmp, path).map_err(io("replace", path))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{OutputOptions, write_frame};
    use soltex_raster::Frame;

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

    #[test]
    fn failed_rename_removes_the_temporary() {
        // The target is an existing non-empty directory: the rename fails after the bytes
        // were written, and the temporary must disappear.
        let dir = TempDir::new("rename");
        let target = dir.0.join("out.png");
        fs::create_dir(&target).unwrap();
        fs::write(target.join("keep"), b"x").unwrap();
        let err = write_frame(&target, &frame(), &OutputOptions::default()).unwrap_err();
        assert!(matches!(err, ImageError::Io { .. }), "{err:?}");
        assert!(err.to_string().contains("out.png"), "{err}");
        assert_eq!(dir.entries(), vec!["out.png"]);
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
        let err = write_frame(target, &frame(), &OutputOptions::default()).unwrap_err();
        assert!(matches!(err, ImageError::Io { .. }), "{err:?}");
        assert!(err.to_string().contains("`/proc`"), "{err}");
        assert!(!target.exists());
    }
}
