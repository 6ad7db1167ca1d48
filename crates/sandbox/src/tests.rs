//! Unit tests of the sandbox rules on real files: symlinks out, `..` climbs, FIFOs (which must
//! never block), devices, `/proc`, directories, sockets, size limits and files swapped after
//! the check.

use super::*;
use std::ffi::CString;
use std::os::unix::ffi::OsStrExt;
use std::sync::mpsc;
use std::time::Duration;

/// A fresh scratch folder with a `root/` (the sandbox) and an `outside/` beside it.
fn scratch(test: &str) -> (PathBuf, PathBuf) {
    let base = std::env::temp_dir().join(format!("soltex-sandbox-{}-{test}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let root = base.join("root");
    std::fs::create_dir_all(root.join("sub")).unwrap();
    std::fs::create_dir_all(base.join("outside")).unwrap();
    std::fs::write(base.join("outside/secret.txt"), b"secret").unwrap();
    std::fs::write(root.join("ok.txt"), b"fine").unwrap();
    (base, root)
}

fn mkfifo(p: &Path) {
    let c = CString::new(p.as_os_str().as_bytes()).unwrap();
    // SAFETY: a valid NUL-terminated path; mkfifo only creates the node.
    let r = unsafe { libc::mkfifo(c.as_ptr(), 0o600) };
    assert_eq!(r, 0, "mkfifo {}", p.display());
}

fn refusal(r: Result<Vec<u8>, ReadError>) -> Refusal {
    match r {
        Err(ReadError::Refused { why, .. }) => why,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

/// Runs `f` on another thread and fails (instead of hanging) if it takes more than 5 s.
fn within_5s<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(Duration::from_secs(5))
        .expect("the read blocked (FIFO opened?)")
}

#[test]
fn a_file_below_the_root_is_read() {
    let (_base, root) = scratch("ok");
    let sb = Sandbox::new([&root]);
    assert_eq!(sb.read(&root.join("ok.txt"), 100).unwrap(), b"fine");
    // `..` that stays inside is fine.
    assert_eq!(sb.read(&root.join("sub/../ok.txt"), 100).unwrap(), b"fine");
    // A symlink inside the root to a file inside it is fine.
    std::os::unix::fs::symlink(root.join("ok.txt"), root.join("sub/link.txt")).unwrap();
    assert_eq!(sb.read(&root.join("sub/link.txt"), 100).unwrap(), b"fine");
}

#[test]
fn a_dotdot_climb_out_is_refused() {
    let (base, root) = scratch("climb");
    let sb = Sandbox::new([&root]);
    // Said the same way whether the file exists or not (no existence probe).
    let why = refusal(sb.read(&root.join("../outside/secret.txt"), 100));
    assert_eq!(why, Refusal::Outside { resolved: None });
    let why = refusal(sb.read(&root.join("../outside/no-such.txt"), 100));
    assert_eq!(why, Refusal::Outside { resolved: None });
    // An absolute path outside: no "leads to".
    let abs = base.join("outside/secret.txt").canonicalize().unwrap();
    assert_eq!(
        refusal(sb.read(&abs, 100)),
        Refusal::Outside { resolved: None }
    );
    // The root's name as a prefix of a sibling is not "below" it.
    std::fs::create_dir_all(base.join("rootx")).unwrap();
    std::fs::write(base.join("rootx/f.txt"), b"x").unwrap();
    assert!(matches!(
        refusal(sb.read(&base.join("rootx/f.txt"), 100)),
        Refusal::Outside { .. }
    ));
}

#[test]
fn a_symlink_out_is_refused() {
    let (base, root) = scratch("symlink");
    std::os::unix::fs::symlink(base.join("outside/secret.txt"), root.join("link.txt")).unwrap();
    // A symlinked folder that leads out, too.
    std::os::unix::fs::symlink(base.join("outside"), root.join("dirlink")).unwrap();
    let sb = Sandbox::new([&root]);
    for p in ["link.txt", "dirlink/secret.txt"] {
        let e = sb.read(&root.join(p), 100).unwrap_err();
        assert!(
            matches!(
                &e,
                ReadError::Refused {
                    why: Refusal::Outside { resolved: Some(_) },
                    ..
                }
            ),
            "{p}: {e:?}"
        );
        assert!(e.to_string().contains("leads to"), "{e}");
    }
    // --allow-read of the outside folder widens it.
    let wide = Sandbox::new([root.clone(), base.join("outside")]);
    assert_eq!(wide.read(&root.join("link.txt"), 100).unwrap(), b"secret");
}

#[test]
fn a_fifo_is_refused_without_blocking() {
    let (_base, root) = scratch("fifo");
    let fifo = root.join("pipe.stx");
    mkfifo(&fifo);
    let sb = Sandbox::new([&root]);
    let f = fifo.clone();
    let r = within_5s(move || sb.read(&f, 100));
    assert_eq!(refusal(r), Refusal::NotRegular(FileKind::Fifo));
    // The command-line scene's read as well.
    let r = within_5s(move || read_regular(&fifo, 100));
    assert_eq!(refusal(r), Refusal::NotRegular(FileKind::Fifo));
}

#[test]
fn dev_zero_is_never_read() {
    // Even with the whole file system allowed.
    let sb = Sandbox::new(["/"]);
    let r = within_5s(move || sb.read(Path::new("/dev/zero"), 100));
    assert_eq!(refusal(r), Refusal::NotRegular(FileKind::CharDevice));
    let r = within_5s(|| read_regular(Path::new("/dev/zero"), 100));
    assert_eq!(refusal(r), Refusal::NotRegular(FileKind::CharDevice));
    // /dev/stdin and friends resolve to a device or a pipe: refused as well.
    let sb = Sandbox::new(["/"]);
    assert!(sb.read(Path::new("/dev/null"), 100).is_err());
}

#[test]
fn proc_is_never_read() {
    let sb = Sandbox::new(["/"]);
    let why = refusal(sb.read(Path::new("/proc/self/environ"), 1 << 20));
    assert!(matches!(why, Refusal::Pseudo { .. }), "{why:?}");
    assert!(why.to_string().contains("/proc"), "{why}");
    // Without "/" as a root it is refused as well (the pseudo rule comes first).
    let (_base, root) = scratch("proc");
    let sb = Sandbox::new([&root]);
    assert!(matches!(
        refusal(sb.read(Path::new("/proc/self/environ"), 1 << 20)),
        Refusal::Pseudo { .. }
    ));
    // A symlink into /proc is followed to it and refused.
    std::os::unix::fs::symlink("/proc/self/environ", root.join("env.stx")).unwrap();
    assert!(matches!(
        refusal(sb.read(&root.join("env.stx"), 1 << 20)),
        Refusal::Pseudo { .. }
    ));
}

#[test]
fn a_directory_and_a_socket_are_refused() {
    let (_base, root) = scratch("dir");
    let sb = Sandbox::new([&root]);
    assert_eq!(
        refusal(sb.read(&root.join("sub"), 100)),
        Refusal::NotRegular(FileKind::Directory)
    );
    assert_eq!(
        refusal(read_regular(&root.join("sub"), 100)),
        Refusal::NotRegular(FileKind::Directory)
    );
    let sock = root.join("s.sock");
    let _listener = std::os::unix::net::UnixListener::bind(&sock).unwrap();
    assert_eq!(
        refusal(sb.read(&sock, 100)),
        Refusal::NotRegular(FileKind::Socket)
    );
}

#[test]
fn too_large_is_refused_before_reading() {
    let (_base, root) = scratch("large");
    std::fs::write(root.join("big.txt"), vec![b'x'; 11]).unwrap();
    std::fs::write(root.join("exact.txt"), vec![b'x'; 10]).unwrap();
    let sb = Sandbox::new([&root]);
    assert_eq!(
        refusal(sb.read(&root.join("big.txt"), 10)),
        Refusal::TooLarge {
            size: 11,
            limit: 10
        }
    );
    assert_eq!(sb.read(&root.join("exact.txt"), 10).unwrap().len(), 10);
    assert_eq!(
        refusal(read_regular(&root.join("big.txt"), 10)),
        Refusal::TooLarge {
            size: 11,
            limit: 10
        }
    );
    // A sparse 17 MiB file: refused from its size, nothing read.
    let f = File::create(root.join("sparse.stx")).unwrap();
    f.set_len(17 << 20).unwrap();
    let why = refusal(read_regular(&root.join("sparse.stx"), MAX_SOURCE_BYTES));
    assert_eq!(
        why,
        Refusal::TooLarge {
            size: 17 << 20,
            limit: MAX_SOURCE_BYTES
        }
    );
    assert!(why.to_string().contains("16 MiB"), "{why}");
}

#[test]
fn missing_files_are_io_errors_and_missing_roots_are_dropped() {
    let (base, root) = scratch("missing");
    let sb = Sandbox::new([root.clone(), base.join("no-such-dir"), root.join("ok.txt")]);
    assert_eq!(sb.roots().count(), 1, "only the real directory is a root");
    match sb.read(&root.join("nope.txt"), 100) {
        Err(ReadError::Io { not_found, .. }) => assert!(not_found),
        other => panic!("{other:?}"),
    }
    // A missing file outside the roots is refused, not reported missing (no existence probe).
    for p in [
        base.join("outside/nope.txt"),
        root.join("../../../../../../../../no/such/file"),
    ] {
        assert_eq!(
            refusal(sb.read(&p, 100)),
            Refusal::Outside { resolved: None },
            "{}",
            p.display()
        );
    }
    match sb.read(&root.join("sub/../nope.txt"), 100) {
        Err(ReadError::Io { not_found, .. }) => assert!(not_found),
        other => panic!("{other:?}"),
    }
    // No roots: nothing at all.
    let none = Sandbox::new(Vec::<PathBuf>::new());
    assert!(matches!(
        refusal(none.read(&root.join("ok.txt"), 100)),
        Refusal::Outside { .. }
    ));
    assert!(
        none.rule(&Refusal::Outside { resolved: None })
            .contains("--allow-read")
    );
}

#[test]
fn a_file_swapped_after_the_check_is_refused() {
    let (base, root) = scratch("swap");
    let sb = Sandbox::new([&root]);
    let p = root.join("ok.txt");
    // Replaced by a symlink to a secret: O_NOFOLLOW on the canonical path stops it.
    let c = sb.check(&p).unwrap();
    std::fs::remove_file(&p).unwrap();
    std::os::unix::fs::symlink(base.join("outside/secret.txt"), &p).unwrap();
    assert_eq!(refusal(read_checked(&c, 100)), Refusal::Changed);
    // Replaced by another file (another inode): the handle's identity differs.
    std::fs::remove_file(&p).unwrap();
    std::fs::write(&p, b"fine").unwrap();
    // (The new file exists before the old one goes, so its inode cannot be reused.)
    let c = sb.check(&p).unwrap();
    std::fs::write(root.join("other.txt"), b"other").unwrap();
    std::fs::rename(root.join("other.txt"), &p).unwrap();
    assert_eq!(refusal(read_checked(&c, 100)), Refusal::Changed);
    // Replaced by a FIFO: refused without blocking.
    let c = sb.check(&p).unwrap();
    std::fs::remove_file(&p).unwrap();
    mkfifo(&p);
    let r = within_5s(move || read_checked(&c, 100));
    assert_eq!(refusal(r), Refusal::NotRegular(FileKind::Fifo));
}
