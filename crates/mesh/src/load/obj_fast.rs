//! A fast reader for the OBJ files `tobj` reads without trouble: it gives exactly the
//! `tobj::Model`s that `tobj::load_obj_buf` gives under [`super::from_obj`]'s options
//! (`single_index`, no triangulation, points and lines ignored), or `None` — and then the
//! caller parses the file with `tobj`, so every error, and every construct this reader does not
//! take (a `v` with a weight or colours, an index of 0 or out of range, a non-ASCII byte, a
//! bad number, an empty `usemtl`, an empty face), is `tobj`'s own, message for message. Knows
//! nothing about meshes beyond `tobj`'s structures; the fanning and checks stay in `from_obj`.
//!
//! What it reproduces of `tobj` 4.0 (`parse_obj_line`, `export_faces`), all tested against it
//! (`tests.rs`, generated files and every OBJ in the repository):
//! - lines split at `\n`, words at Unicode's ASCII white space (`split_whitespace`: space,
//!   tab, LF, VT, FF, CR); a first word `#` or none skips the line, an unknown one is ignored;
//!   there are no line continuations (a `\` is a word, as in `tobj`);
//! - `v x y z` (exactly three words), `vt u v`, `vn x y z` (`tobj` ignores words after the
//!   second and third), numbers by Rust's `f32` parser;
//! - `f` and `l` alike: one to three `/`-separated parts a vertex, an empty part missing, a
//!   negative index relative to the counts read so far; one or two vertices make a point or a
//!   line (ignored, but they still count as faces when an `o` or `g` ends an object);
//! - `o` and `g` end the current object if it has faces; each object's vertices are the
//!   distinct (v, vt, vn) triples in order of first use, and positions, texture coordinates
//!   and normals are bounds-checked when the object ends, against the counts read by then;
//! - `usemtl NAME` changes nothing (no material is ever loaded), `mtllib` opens nothing.
//!
//! Memory: the file's words, at most 12 bytes a face vertex (of at least two bytes of text)
//! and 4 per number, plus `tobj`'s output; no hash table unless a position is used with two
//! different (vt, vn) pairs in one object.

use std::collections::HashMap;

/// Parse `bytes` as `tobj` would, or `None` where `tobj` must (see the module doc).
pub(super) fn parse(bytes: &[u8]) -> Option<Vec<tobj::Model>> {
    if !bytes.is_ascii() {
        return None;
    }
    let text = std::str::from_utf8(bytes).ok()?;
    let mut st = State::default();
    for line in text.split('\n') {
        st.line(line)?;
    }
    st.pop_model()?;
    Some(st.models)
}

/// A face vertex: (v, vt, vn), [`MISSING`] where a part is empty or absent.
type Corner = [u32; 3];
const MISSING: u32 = u32::MAX;

#[derive(Default)]
struct State {
    models: Vec<tobj::Model>,
    pos: Vec<f32>,
    texcoord: Vec<f32>,
    normal: Vec<f32>,
    /// The current object's face vertices and the number of vertices of each face (points
    /// and lines included: `tobj` counts them when deciding whether an object has ended).
    corners: Vec<Corner>,
    arities: Vec<u32>,
    name: Option<String>,
    dedup: Dedup,
}

fn is_space(b: u8) -> bool {
    matches!(b, b' ' | b'\t' | b'\n' | b'\x0B' | b'\x0C' | b'\r')
}

/// The words of an ASCII line, found byte by byte (no UTF-8 decoding: the file is ASCII).
fn words(line: &str) -> Words<'_> {
    Words { line, at: 0 }
}

struct Words<'a> {
    line: &'a str,
    at: usize,
}

impl<'a> Iterator for Words<'a> {
    type Item = &'a str;

    fn next(&mut self) -> Option<&'a str> {
        let b = self.line.as_bytes();
        let mut i = self.at;
        while i < b.len() && is_space(b[i]) {
            i += 1;
        }
        if i == b.len() {
            self.at = i;
            return None;
        }
        let start = i;
        while i < b.len() && !is_space(b[i]) {
            i += 1;
        }
        self.at = i;
        // Both ends are at ASCII bytes (or the end), so they are character boundaries.
        self.line.get(start..i)
    }
}

impl State {
    fn line(&mut self, line: &str) -> Option<()> {
        let mut w = words(line);
        match w.next() {
            None | Some("#") => {}
            Some("v") => {
                floats(&mut w, &mut self.pos, 3)?;
                if w.next().is_some() {
                    return None; // a weight or colours: tobj's rules
                }
            }
            Some("vt") => floats(&mut w, &mut self.texcoord, 2)?,
            Some("vn") => floats(&mut w, &mut self.normal, 3)?,
            Some("f") | Some("l") => {
                let counts = [
                    self.pos.len() / 3,
                    self.texcoord.len() / 2,
                    self.normal.len() / 3,
                ];
                let before = self.corners.len();
                for word in w {
                    self.corners.push(corner(word, counts)?);
                }
                let n = self.corners.len() - before;
                if n == 0 {
                    return None;
                }
                self.arities.push(u32::try_from(n).ok()?);
            }
            Some("o") | Some("g") => {
                if !self.arities.is_empty() {
                    self.pop_model()?;
                }
                let name = line[1..].trim();
                self.name = (!name.is_empty()).then(|| name.to_string());
            }
            Some("usemtl") => {
                let (_, name) = line.split_once(' ')?;
                if name.trim().is_empty() {
                    return None;
                }
            }
            Some(_) => {}
        }
        Some(())
    }

    /// `tobj`'s `export_faces` for the current object, then a fresh object.
    fn pop_model(&mut self) -> Option<()> {
        let mut mesh = tobj::Mesh::default();
        let mut all_triangles = true;
        self.dedup.start(self.pos.len() / 3);
        let (corners, arities) = (
            std::mem::take(&mut self.corners),
            std::mem::take(&mut self.arities),
        );
        let mut at = 0usize;
        for &arity in &arities {
            let face = &corners[at..at + arity as usize];
            at += arity as usize;
            if arity < 3 {
                continue; // points and lines: ignored
            }
            for c in face {
                self.add_vertex(&mut mesh, *c)?;
            }
            if arity != 3 {
                all_triangles = false;
            }
            mesh.face_arities.push(arity);
        }
        if all_triangles {
            mesh.face_arities = Vec::new();
        }
        // The buffers back, emptied, for the next object.
        (self.corners, self.arities) = (corners, arities);
        self.corners.clear();
        self.arities.clear();
        let name = self
            .name
            .clone()
            .unwrap_or_else(|| "unnamed_object".to_string());
        self.models.push(tobj::Model::new(mesh, name));
        Some(())
    }

    fn add_vertex(&mut self, mesh: &mut tobj::Mesh, c: Corner) -> Option<()> {
        let next = u32::try_from(mesh.positions.len() / 3).ok()?;
        let (index, new) = self.dedup.index(c, next);
        mesh.indices.push(index);
        if !new {
            return Some(());
        }
        let v = c[0] as usize;
        mesh.positions
            .extend_from_slice(self.pos.get(v * 3..v * 3 + 3)?);
        if !self.texcoord.is_empty() && c[1] != MISSING {
            let t = c[1] as usize;
            mesh.texcoords
                .extend_from_slice(self.texcoord.get(t * 2..t * 2 + 2)?);
        }
        if !self.normal.is_empty() && c[2] != MISSING {
            let n = c[2] as usize;
            mesh.normals
                .extend_from_slice(self.normal.get(n * 3..n * 3 + 3)?);
        }
        Some(())
    }
}

/// Exactly `n` numbers from `w` onto `out` (`tobj`'s `parse_floatn`: words after them are
/// the caller's).
fn floats<'a>(w: &mut impl Iterator<Item = &'a str>, out: &mut Vec<f32>, n: usize) -> Option<()> {
    for _ in 0..n {
        out.push(w.next()?.parse().ok()?);
    }
    Some(())
}

/// One face vertex `v`, `v/vt`, `v//vn` or `v/vt/vn`, negative indices relative to `counts`
/// (positions, texture coordinates, normals read so far). Only indices `tobj` would take as
/// they are (1-based, or negative and inside what was read) are accepted here; an index of 0
/// or one past the start is left to `tobj`. Whether an index is below the counts at the end of
/// the object is checked then.
fn corner(word: &str, counts: [usize; 3]) -> Option<Corner> {
    let mut c = [MISSING; 3];
    for (k, part) in word.as_bytes().split(|&b| b == b'/').enumerate() {
        if k >= 3 {
            return None;
        }
        if part.is_empty() {
            continue;
        }
        let x = integer(part)?;
        let i = if x < 0 { counts[k] as i64 + x } else { x - 1 };
        if !(0..i64::from(MISSING)).contains(&i) {
            return None;
        }
        c[k] = i as u32;
    }
    Some(c)
}

/// `[+-]digits` as `i64::from_str` reads it; `None` for anything else or above 2^40 (no OBJ
/// this reader takes has such an index: it is left to `tobj`).
fn integer(s: &[u8]) -> Option<i64> {
    let (negative, digits) = match s.split_first()? {
        (b'-', rest) => (true, rest),
        (b'+', rest) => (false, rest),
        _ => (false, s),
    };
    if digits.is_empty() || digits.len() > 12 {
        return None;
    }
    let mut x: i64 = 0;
    for &d in digits {
        if !d.is_ascii_digit() {
            return None;
        }
        x = x * 10 + i64::from(d - b'0');
    }
    Some(if negative { -x } else { x })
}

/// The vertex numbering of one object: the distinct corners in order of first use. The first
/// (vt, vn) seen with each position is kept in arrays indexed by position (stamped with the
/// object, so nothing is cleared between objects); only a position used with a second pair
/// goes to a hash table (std's, keyed randomly: crafted files cannot make it slow).
#[derive(Default)]
struct Dedup {
    object: u32,
    stamp: Vec<u32>,
    first: Vec<(u32, u32, u32)>,
    extra: HashMap<Corner, u32>,
}

impl Dedup {
    fn start(&mut self, positions: usize) {
        self.object = self.object.wrapping_add(1);
        if self.object == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.object = 1;
        }
        if self.stamp.len() < positions {
            self.stamp.resize(positions, 0);
            self.first.resize(positions, (0, 0, 0));
        }
        self.extra = HashMap::new();
    }

    /// The vertex index of `c` and whether it is new (then `next` is its index).
    fn index(&mut self, c: Corner, next: u32) -> (u32, bool) {
        let v = c[0] as usize;
        let Some(stamp) = self.stamp.get_mut(v) else {
            // Out of range: a new vertex, which `add_vertex` then refuses.
            return (next, true);
        };
        if *stamp != self.object {
            *stamp = self.object;
            self.first[v] = (c[1], c[2], next);
            return (next, true);
        }
        let (vt, vn, i) = self.first[v];
        if (vt, vn) == (c[1], c[2]) {
            return (i, false);
        }
        match self.extra.entry(c) {
            std::collections::hash_map::Entry::Occupied(e) => (*e.get(), false),
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert(next);
                (next, true)
            }
        }
    }
}

#[cfg(test)]
mod tests;
