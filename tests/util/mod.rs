//! Test harness for driving the real `soltex` binary (ripgrep's `tests/util.rs`): a fresh
//! temporary [`Dir`] per test and a [`TestCommand`] that runs the binary inside it. Knows
//! nothing about scenes.

#![allow(dead_code)]

pub mod corpus;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// The repository root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A fresh, empty directory under `target/` for one test.
pub struct Dir {
    pub path: PathBuf,
}

impl Dir {
    pub fn new(name: &str) -> Dir {
        let n = COUNTER.fetch_add(1, Ordering::SeqCst);
        let path = root()
            .join("target")
            .join("soltex-tests")
            .join(format!("{name}-{}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&path);
        std::fs::create_dir_all(&path).expect("create test dir");
        Dir { path }
    }

    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let p = self.path.join(name);
        if let Some(parent) = p.parent() {
            std::fs::create_dir_all(parent).expect("create parent");
        }
        std::fs::write(&p, text).expect("write file");
        p
    }

    pub fn write_bytes(&self, name: &str, bytes: &[u8]) -> PathBuf {
        let p = self.path.join(name);
        std::fs::write(&p, bytes).expect("write file");
        p
    }

    pub fn join(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// A command running `soltex ARGS` with this directory as the working directory.
    pub fn soltex(&self, args: &[&str]) -> TestCommand {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_soltex"));
        cmd.current_dir(&self.path)
            .args(args)
            .env("NO_COLOR", "1")
            .env_remove("SOLTEX_SHADERS");
        TestCommand { cmd }
    }

    /// Every file in the directory (names), sorted.
    pub fn files(&self) -> Vec<String> {
        names(&self.path)
    }
}

/// Every name in `dir` (dot files included), sorted; empty when it cannot be read.
pub fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|r| {
            r.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

pub struct TestCommand {
    pub cmd: Command,
}

/// What a finished run printed and returned.
pub struct Run {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

impl TestCommand {
    pub fn arg(mut self, a: impl AsRef<std::ffi::OsStr>) -> TestCommand {
        self.cmd.arg(a);
        self
    }

    pub fn run(mut self) -> Run {
        let out: Output = self.cmd.output().expect("run soltex");
        Run {
            code: out.status.code().unwrap_or(-1),
            stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        }
    }

    /// Runs and asserts success, returning stdout.
    pub fn ok(self) -> Run {
        let r = self.run();
        assert_eq!(
            r.code, 0,
            "soltex failed\nstdout:\n{}\nstderr:\n{}",
            r.stdout, r.stderr
        );
        r
    }

    /// Runs and asserts the exit code.
    pub fn fails_with(self, code: i32) -> Run {
        let r = self.run();
        assert_eq!(
            r.code, code,
            "expected exit {code}\nstdout:\n{}\nstderr:\n{}",
            r.stdout, r.stderr
        );
        assert!(
            !r.stderr.contains("panicked"),
            "soltex panicked:\n{}",
            r.stderr
        );
        r
    }
}

/// Absolute path of a file in the repository.
pub fn repo(path: &str) -> PathBuf {
    root().join(path)
}

pub fn exists(p: &Path) -> bool {
    p.exists()
}

/// An EXR file read back: its width and each channel's samples by name (`R`, `depth.Z`, …).
pub struct Exr {
    pub width: usize,
    pub channels: Vec<(String, Vec<f32>)>,
}

impl Exr {
    /// Reads every channel of the first layer of `path` once.
    pub fn read(path: &Path) -> Exr {
        use exr::prelude::*;
        let img = read_all_flat_layers_from_file(path).expect("EXR reads back");
        let layer = &img.layer_data[0];
        let n = layer.size.area();
        let channels = layer
            .channel_data
            .list
            .iter()
            .map(|c| {
                let v = (0..n)
                    .map(|i| c.sample_data.value_by_flat_index(i).to_f32())
                    .collect();
                (c.name.to_string(), v)
            })
            .collect();
        Exr {
            width: layer.size.width(),
            channels,
        }
    }

    pub fn names(&self) -> Vec<&str> {
        self.channels.iter().map(|(n, _)| n.as_str()).collect()
    }

    /// The value of channel `name` at pixel (x, y); panics naming the channel if it is absent.
    pub fn at(&self, name: &str, x: usize, y: usize) -> f32 {
        let (_, v) = self
            .channels
            .iter()
            .find(|(n, _)| n == name)
            .unwrap_or_else(|| panic!("no channel {name} in {:?}", self.names()));
        v[y * self.width + x]
    }
}
