//! Tests of the atomic writer: complete files or none, refused targets, temporaries never
//! shared, predicted nor left behind, interruption.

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
    let err = write_frame(&dir.0.join("out.jpg"), &frame(), &OutputOptions::default()).unwrap_err();
    assert!(matches!(err, ImageError::UnsupportedExtension { .. }));
    assert!(err.to_string().contains("out.jpg"), "{err}");
    // Even with a frame that could not be encoded, the extension is reported first.
    let mut bad = frame();
    bad.rgba.clear();
    let err = write_frame(&dir.0.join("out.tiff"), &bad, &OutputOptions::default()).unwrap_err();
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
    let err = write_frame(&ro.join("out.png"), &frame(), &OutputOptions::default()).unwrap_err();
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
