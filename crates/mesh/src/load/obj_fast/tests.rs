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

#[test]
fn named_cases_are_taken_and_agree_with_tobj() {
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0.5\nv 2 0 0\nv 2 1 0\n";
    let cases: &[(&str, String)] = &[
        ("negative indices", format!("{tri}f -6 -5 -4\nf -5 -3 -4\n")),
        (
            "normals on some corners only",
            format!("{tri}vn 0 0 1\nf 1//1 2//1 3\n"),
        ),
        (
            "normals on every corner, one unusable",
            format!("{tri}vn 0 0 1\nvn 0 0 0\nf 1//1 2//1 3//2\n"),
        ),
        (
            "one position, two normals (the hash table)",
            format!("{tri}vn 0 0 1\nvn 0 1 0\nf 1//1 2//1 3//1\nf 1//2 3//2 4//2\n"),
        ),
        (
            "mixed triangles, quads and polygons",
            format!("{tri}f 1 2 3\nf 1 2 4 3\nf 1 2 5 6 4 3\n"),
        ),
        (
            "groups and objects, normals in one only",
            format!("{tri}vn 0 0 1\ng a\nf 1//1 2//1 3//1\ng b\nf 2 5 6\no c\nf 4 5 6 3\n"),
        ),
        ("an empty object", format!("{tri}o a\no b\nf 1 2 3\ng\n")),
        (
            "materials and smoothing",
            format!(
                "mtllib a.mtl b.mtl\n{tri}usemtl wood\ns 1\nf 1 2 3\nusemtl  stone \nf 2 5 6\n"
            ),
        ),
        (
            "comments and blank lines",
            format!("# a model\n\n{tri}#\n  \t\nf 1 2 3\n# end"),
        ),
        (
            "CRLF",
            format!("{tri}f 1 2 3\nf 2 5 6\n").replace('\n', "\r\n"),
        ),
        (
            "texture coordinates",
            format!("{tri}vt 0 0\nvt 1 0 0\nf 1/1 2/2 3/1\nf 1/1/ 2/2 3/1\n"),
        ),
        (
            "points and lines",
            format!("{tri}l 1 2\nf 1\nf 1 2 3\nl 2 3 4\np 1\n"),
        ),
        (
            "a face before its positions and normals",
            "f 1//1 2//1 3//2\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nvn 0 0 -1\n".into(),
        ),
        (
            "corners named before and after their positions are read",
            "f 1 2 3\nf 3 2 1\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 2 3 1\nv 1 1 1\nf 4 1 -2\n"
                .into(),
        ),
        (
            "no final newline, tabs and vertical tabs",
            format!("{tri}f\t1\t2\x0B3\nf 2 5 6"),
        ),
    ];
    for (what, text) in cases {
        assert_eq!(check(text.as_bytes()), Ok(true), "{what}:\n{text}");
    }
}

#[test]
fn bad_files_are_left_to_tobj_and_name_the_path() {
    let path = Path::new("models/bad.obj");
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";
    let files: Vec<Vec<u8>> = vec![
        format!("{tri}f 1 2 4\n").into(),
        format!("{tri}f 1 2 -4\n").into(),
        format!("{tri}f 1 2 0\n").into(),
        format!("{tri}vn 0 0 1\nf 1//2 2//1 3//1\n").into(),
        format!("v 0 zero 0\n{tri}f 1 2 3\n").into(),
        format!("{tri}f 1 2 3\nvn 1 2\n").into(),
        format!("{tri}f 1 2 3/x\n").into(),
        [tri.as_bytes(), b"f 1 2 \xff\n"].concat(),
    ];
    for bytes in &files {
        assert!(parse(bytes).is_none(), "{}", String::from_utf8_lossy(bytes));
        let fast = crate::load::from_obj::load_obj(path, bytes).unwrap_err();
        let slow = tobj_mesh(path, bytes).unwrap_err();
        assert_eq!(fast.to_string(), slow.to_string());
        assert!(fast.to_string().contains("models/bad.obj"), "{fast}");
    }
    // Not ASCII, but a good file: left to tobj, which reads it.
    let text = format!("{tri}f 1 2 3\n\u{e9}t\u{e9} 1\n");
    assert!(parse(text.as_bytes()).is_none());
    let fast = crate::load::from_obj::load_obj(path, text.as_bytes()).unwrap();
    same_mesh(&fast, &tobj_mesh(path, text.as_bytes()).unwrap()).unwrap();
}

#[test]
fn too_many_triangles_are_refused_by_count() {
    // One polygon of MAX_TRIANGLES + 3 vertices: a triangle over the limit, in 8 MB of text.
    let mut text = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\nf");
    for _ in 0..crate::MAX_TRIANGLES + 3 {
        text.push_str(" 1");
    }
    assert!(parse(text.as_bytes()).is_none());
    let e = crate::load::from_obj::load_obj(Path::new("big.obj"), text.as_bytes()).unwrap_err();
    assert!(matches!(e, MeshError::TooLarge { .. }), "{e}");
    assert!(e.to_string().contains("big.obj"), "{e}");
}

#[test]
fn random_and_mutated_bytes_never_panic_and_agree_with_tobj() {
    // Bytes drawn mostly from what OBJ text is made of, and small clean files with a few
    // bytes changed, inserted or removed: no panic, and every file taken is tobj's.
    let alphabet = b"0123456789 0123456789 //--..\n\n\r\tvvvnttffogle#+";
    let mut r = Rng(0x0BAD_F00D_5EED_1234);
    let mut taken = 0;
    for k in 0..6000u64 {
        let bytes: Vec<u8> = if k % 2 == 0 {
            (0..r.below(300))
                .map(|_| {
                    if r.chance(3) {
                        r.below(256) as u8
                    } else {
                        alphabet[r.below(alphabet.len() as u64) as usize]
                    }
                })
                .collect()
        } else {
            let mut b = file(&mut r, true).into_bytes();
            for _ in 0..1 + r.below(4) {
                let at = r.below(b.len() as u64 + 1) as usize;
                let byte = if r.chance(70) {
                    alphabet[r.below(alphabet.len() as u64) as usize]
                } else {
                    r.below(256) as u8
                };
                match r.below(3) {
                    0 if at < b.len() => b[at] = byte,
                    1 if at < b.len() => {
                        b.remove(at);
                    }
                    _ => b.insert(at, byte),
                }
            }
            b
        };
        match check(&bytes) {
            Ok(t) => taken += usize::from(t),
            Err(e) => panic!("case {k}: {e}\n{:?}", String::from_utf8_lossy(&bytes)),
        }
    }
    assert!(taken > 500, "taken {taken}");
}
