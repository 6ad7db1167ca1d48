//! Differential tests of the fast OBJ reader against the `tobj` path (`tobj`'s models, then
//! `meshes_of`), mesh for mesh, bit for bit: generated files (clean ones,
//! which it must take, and broken ones, which it must take identically or leave to `tobj`)
//! and every `.obj` in the repository.

use super::parse;
use crate::load::from_obj::{meshes_of, tobj_models};
use crate::{Mesh, MeshError};
use glam::Vec3;
use std::path::{Path, PathBuf};

/// A small deterministic generator (xorshift64*), so a failure names a seed that repeats.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn chance(&mut self, percent: u64) -> bool {
        self.below(100) < percent
    }
    fn pick<'a>(&mut self, xs: &[&'a str]) -> &'a str {
        xs[self.below(xs.len() as u64) as usize]
    }
}

/// Whether two meshes are the same bit for bit (NaN payloads and the sign of zero included).
fn same_mesh(a: &Mesh, b: &Mesh) -> Result<(), String> {
    let bits = |v: &[Vec3]| -> Vec<[u32; 3]> {
        v.iter().map(|p| p.to_array().map(f32::to_bits)).collect()
    };
    let fields = [
        ("positions", bits(&a.positions) == bits(&b.positions)),
        ("normals", bits(&a.normals) == bits(&b.normals)),
        ("triangles", a.tris == b.tris),
        ("face count", a.face_count == b.face_count),
    ];
    match fields.iter().find(|(_, same)| !same) {
        Some((what, _)) => Err(format!("{what} differ:\n{a:?}\n{b:?}")),
        None => Ok(()),
    }
}

/// The mesh the loader builds from `tobj`'s models (the path every file took before the fast
/// reader), or its error.
fn tobj_mesh(path: &Path, bytes: &[u8]) -> Result<Mesh, MeshError> {
    tobj_models(path, bytes).and_then(|m| meshes_of(path, &m))
}

/// Whether the fast reader agrees with the `tobj` path on `bytes`: `Some(true)` if it took
/// the file.
fn check(bytes: &[u8]) -> Result<bool, String> {
    let path = Path::new("gen.obj");
    // tobj's index arithmetic overflows on some indices before the start (a panic with
    // overflow checks, an error without): those files must be left to it, as before.
    let Ok(slow) = std::panic::catch_unwind(|| tobj_mesh(path, bytes)) else {
        return match parse(bytes) {
            None => Ok(false),
            Some(_) => Err("taken, but tobj panics".into()),
        };
    };
    match parse(bytes) {
        None => Ok(false),
        Some(fast) => {
            let slow = slow.map_err(|e| format!("taken, but the tobj path fails: {e}"))?;
            same_mesh(&fast, &slow)?;
            Ok(true)
        }
    }
}

fn number(r: &mut Rng, clean: bool, bad: u64) -> String {
    let forms = [
        "1",
        "-0.5",
        "1e3",
        "+2",
        ".5",
        "3.",
        "-1.25E-2",
        "0",
        "-0",
        "7.000001",
        "-0.123457",
        "16.777216",
        "16.777217",
        "+.5",
        "0.0000000001",
        "0.00000000001",
        "123456789",
    ];
    let bad_forms = [
        "nan", "inf", "x", "1,5", "--1", "", "0x1", "1e", "\\", ".", "-", "+", "1.2.3", "1-",
    ];
    if !clean && r.chance(bad) {
        return r.pick(&bad_forms).to_string();
    }
    if r.chance(50) {
        format!("{}", (r.below(2001) as f32 - 1000.0) / 64.0)
    } else {
        r.pick(&forms).to_string()
    }
}

/// One face vertex; `counts` = positions, texcoords, normals so far.
fn corner(r: &mut Rng, counts: [usize; 3], clean: bool, bad: u64) -> String {
    let index = |r: &mut Rng, n: usize| -> String {
        if !clean && r.chance(bad) {
            return r
                .pick(&[
                    "0",
                    "-0",
                    "99999",
                    "-99999",
                    "x",
                    "+1",
                    "1.0",
                    "",
                    "+",
                    "-",
                    "1+",
                    "1-1",
                    "0000000000001",
                    "1234567890123",
                ])
                .to_string();
        }
        if n == 0 {
            return "1".into();
        }
        let i = r.below(n as u64) as i64;
        if r.chance(25) {
            format!("{}", i - n as i64)
        } else {
            format!("{}", i + 1)
        }
    };
    let v = index(r, counts[0]);
    let forms = if clean || !r.chance(bad) { 4 } else { 6 };
    let form = r.below(forms);
    match form {
        0 => v,
        1 if counts[1] > 0 || !clean => format!("{v}/{}", index(r, counts[1])),
        2 if counts[2] > 0 || !clean => format!("{v}//{}", index(r, counts[2])),
        3 if (counts[1] > 0 && counts[2] > 0) || !clean => {
            format!("{v}/{}/{}", index(r, counts[1]), index(r, counts[2]))
        }
        4 => format!("{v}/1/1/"),
        5 => format!("{v}/1/1/1"),
        _ => v,
    }
}

/// A generated file: `clean` ones hold only what the fast reader must take.
fn file(r: &mut Rng, clean: bool) -> String {
    // How often a broken part appears, in percent: files from nearly clean to very broken.
    let bad = [1, 2, 5, 20][r.below(4) as usize];
    let mut out = String::new();
    let mut counts = [0usize; 3];
    let lines = 1 + r.below(60);
    for _ in 0..lines {
        let sep = if !clean && r.chance(bad) {
            r.pick(&["\r", "\x1C", "\u{A0}", "\x0B\r"])
        } else {
            r.pick(&[" ", "  ", "\t", " \t ", "\x0B", "\x0C"])
        }
        .to_string();
        let mut words: Vec<String> = Vec::new();
        let kind = if clean || !r.chance(bad) {
            r.below(9)
        } else {
            9 + r.below(5)
        };
        match kind {
            0..=2 => {
                words.push("v".into());
                let n = if clean || !r.chance(bad) {
                    3
                } else {
                    r.pick(&["2", "4", "6", "5"]).parse().unwrap()
                };
                for _ in 0..n {
                    words.push(number(r, clean, bad));
                }
                counts[0] += 1;
            }
            3 => {
                words.push("vt".into());
                for _ in 0..2 + r.below(2) {
                    words.push(number(r, clean, bad));
                }
                counts[1] += 1;
            }
            4 => {
                words.push("vn".into());
                for _ in 0..3 + r.below(2) {
                    words.push(number(r, clean, bad));
                }
                counts[2] += 1;
            }
            5 | 6 => {
                words.push(if r.chance(80) { "f" } else { "l" }.into());
                let n = if clean || !r.chance(bad) {
                    1 + r.below(6)
                } else {
                    r.below(7)
                };
                for _ in 0..n {
                    words.push(corner(r, counts, clean, bad));
                }
            }
            7 => {
                words.push(r.pick(&["o", "g"]).into());
                if r.chance(70) {
                    words.push(r.pick(&["a", "part two", "g", "x\\"]).into());
                }
            }
            8 => words.push(
                r.pick(&[
                    "#",
                    "# a comment",
                    "#x",
                    "s off",
                    "vp 1 2",
                    "mtllib a b.mtl",
                    "usemtl wood",
                    "",
                    "V 1 2 3",
                ])
                .into(),
            ),
            9 => words.push(r.pick(&["usemtl", "usemtl ", "usemtl\tx"]).into()),
            10 => words.push("f 1 2 \\".into()),
            11 => words.push("\u{e9}t\u{e9} 1".into()),
            12 => words.push("v".into()),
            _ => words.push("vn 1 2".into()),
        }
        let lead = if r.chance(10) {
            sep.clone()
        } else {
            String::new()
        };
        out.push_str(&lead);
        out.push_str(&words.join(&sep));
        if r.chance(10) {
            out.push_str(&sep);
        }
        out.push_str(if r.chance(20) { "\r\n" } else { "\n" });
    }
    if r.chance(20) {
        out.pop();
    }
    out
}

#[test]
fn clean_generated_files_are_taken_and_agree_with_tobj() {
    // Positions first, so the clean faces' indices are in range when their object ends.
    for seed in 1..=1500u64 {
        let mut r = Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
        let mut text = String::new();
        for i in 0..1 + r.below(12) {
            text.push_str(&format!(
                "v {i} {} 0.5\nvt 0.{i} 1\nvn 0 0 {}\n",
                i * 2,
                i + 1
            ));
        }
        text.push_str(&file(&mut r, true));
        match check(text.as_bytes()) {
            Ok(true) => {}
            Ok(false) => panic!("seed {seed}: a clean file was left to tobj:\n{text}"),
            Err(e) => panic!("seed {seed}: {e}\n{text}"),
        }
    }
}

#[test]
fn broken_generated_files_agree_with_tobj_or_are_left_to_it() {
    let (mut taken, mut left) = (0, 0);
    for seed in 1..=4000u64 {
        let mut r = Rng(seed.wrapping_mul(0xD1B5_4A32_D192_ED03) | 1);
        let text = file(&mut r, false);
        match check(text.as_bytes()) {
            Ok(true) => taken += 1,
            Ok(false) => left += 1,
            Err(e) => panic!("seed {seed}: {e}\n{text:?}"),
        }
    }
    // Both paths are exercised, or this test would show nothing.
    assert!(taken > 400 && left > 400, "taken {taken}, left {left}");
}

fn obj_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let p = e.path();
        let name = e.file_name();
        if name == "target" || name == ".git" {
            continue;
        }
        if p.is_dir() {
            obj_files(&p, out);
        } else if p.extension().is_some_and(|x| x.eq_ignore_ascii_case("obj")) {
            out.push(p);
        }
    }
}

#[test]
fn every_obj_in_the_repository_reads_as_tobj_reads_it() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let mut files = Vec::new();
    obj_files(&root, &mut files);
    assert!(files.len() >= 5, "found {files:?}");
    for p in &files {
        let bytes = std::fs::read(p).unwrap();
        let fast = crate::load::from_obj::load_obj(p, &bytes);
        let slow = tobj_mesh(p, &bytes);
        match (fast, slow) {
            (Ok(a), Ok(b)) => same_mesh(&a, &b).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{}", p.display()),
            (a, b) => panic!("{}: {a:?} / {b:?}", p.display()),
        }
        check(&bytes).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    }
}

#[test]
fn a_smooth_sphere_with_and_without_normals_is_taken() {
    let mut text = String::new();
    let (slices, stacks) = (24, 12);
    for j in 0..=stacks {
        for i in 0..slices {
            let (t, p) = (
                j as f32 / stacks as f32 * 3.1,
                i as f32 / slices as f32 * 6.2,
            );
            text.push_str(&format!(
                "v {} {} {}\n",
                t.sin() * p.cos(),
                t.cos(),
                t.sin() * p.sin()
            ));
            text.push_str(&format!(
                "vn {} {} {}\n",
                t.sin() * p.cos(),
                t.cos(),
                t.sin() * p.sin()
            ));
        }
    }
    let mut faces = String::new();
    for j in 0..stacks {
        for i in 0..slices {
            let a = j * slices + i + 1;
            let b = j * slices + (i + 1) % slices + 1;
            let (c, d) = (a + slices, b + slices);
            faces.push_str(&format!("f {a}//{a} {b}//{b} {d}//{d} {c}//{c}\n"));
        }
    }
    let with = format!("{text}{faces}");
    assert_eq!(check(with.as_bytes()), Ok(true));
    let without: String = with
        .lines()
        .filter(|l| !l.starts_with("vn"))
        .map(|l| {
            format!(
                "{}\n",
                l.replace("//", "/")
                    .split(' ')
                    .map(|w| w.split('/').next().unwrap())
                    .collect::<Vec<_>>()
                    .join(" ")
            )
        })
        .collect();
    assert_eq!(check(without.as_bytes()), Ok(true));
}

#[test]
fn the_model_fuzz_corpus_reads_as_tobj_reads_it() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fuzz-corpus/model_loaders");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap().flatten() {
        let bytes = std::fs::read(e.path()).unwrap();
        check(&bytes).unwrap_or_else(|err| panic!("{}: {err}", e.path().display()));
        n += 1;
    }
    assert!(n > 0, "the corpus {} is empty", dir.display());
}

#[test]
fn numbers_are_rust_s_f32s() {
    // Every word of a sign, digits, a point, digits and an exponent that `number` reads whole
    // gives Rust's f32, bit for bit; every word Rust reads as a finite f32, `number` reads whole.
    let mut r = Rng(0x5DEE_CE66_D1CE_4E5B);
    let mut taken = 0;
    let digit = |r: &mut Rng| char::from(b'0' + r.below(10) as u8);
    for _ in 0..300_000 {
        let mut s = String::new();
        match r.below(4) {
            0 => s.push('-'),
            1 => s.push('+'),
            _ => {}
        }
        for _ in 0..r.below(12) {
            s.push(digit(&mut r));
        }
        if r.chance(80) {
            s.push('.');
            for _ in 0..r.below(13) {
                s.push(digit(&mut r));
            }
        }
        if r.chance(10) {
            s.push(['e', 'E'][r.below(2) as usize]);
            match r.below(3) {
                0 => s.push('-'),
                1 => s.push('+'),
                _ => {}
            }
            for _ in 0..r.below(3) {
                s.push(digit(&mut r));
            }
        }
        let want = s.parse::<f32>().ok().filter(|v| v.is_finite());
        match super::number(s.as_bytes()) {
            Some((v, len)) if len == s.len() => {
                let want = want.unwrap_or_else(|| panic!("{s}: Rust does not read it"));
                assert_eq!(v.to_bits(), want.to_bits(), "{s}");
                taken += 1;
            }
            _ => assert!(want.is_none(), "{s}: Rust reads it, `number` does not"),
        }
    }
    assert!(taken > 100_000, "taken {taken}");
    for (s, whole) in [
        ("16777216", true),
        ("16777217", true),
        ("1e-50", true),
        ("3.4028236e38", false),
        ("0.00000000001", true),
        ("-0", true),
        (".5", true),
        ("5.", true),
        ("+.5", true),
        ("1e", false),
        ("inf", false),
        ("-nan", false),
        (".", false),
        ("-", false),
        ("", false),
    ] {
        let got = super::number(s.as_bytes()).filter(|&(_, len)| len == s.len());
        assert_eq!(got.is_some(), whole, "{s}");
        if let Some((v, _)) = got {
            assert_eq!(v.to_bits(), s.parse::<f32>().unwrap().to_bits(), "{s}");
        }
    }
    assert_eq!(
        super::number(b"-0").unwrap().0.to_bits(),
        (-0.0f32).to_bits()
    );
}
