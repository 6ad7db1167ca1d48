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
    let mut st = State::default();
    // One pass over the bytes: each line is read where it stands (no line or word is copied
    // or split out first), numbers and indices as their digits go by.
    let mut c = Cursor { b: bytes, i: 0 };
    loop {
        st.line(&mut c)?;
        if c.i >= bytes.len() {
            break;
        }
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

/// Unicode's ASCII white space (`split_whitespace`'s): space, tab, LF, VT, FF, CR.
fn is_space(b: u8) -> bool {
    b == b' ' || b.wrapping_sub(b'\t') < 5
}

/// A position in the file's bytes. Lines end at `\n`; words are separated by [`is_space`]
/// bytes, so none runs past the end of its line.
struct Cursor<'a> {
    b: &'a [u8],
    i: usize,
}

impl<'a> Cursor<'a> {
    /// Past the white space before the next word of this line (not past its `\n`).
    fn skip_blank(&mut self) {
        while let Some(&x) = self.b.get(self.i) {
            if x == b'\n' || !is_space(x) {
                break;
            }
            self.i += 1;
        }
    }

    /// The next word of this line, if it has one.
    fn word(&mut self) -> Option<&'a [u8]> {
        self.skip_blank();
        let start = self.i;
        while self.b.get(self.i).is_some_and(|&x| !is_space(x)) {
            self.i += 1;
        }
        (self.i > start).then(|| &self.b[start..self.i])
    }

    /// To the start of the next line (or the end of the file).
    fn next_line(&mut self) {
        self.i = match self.b[self.i.min(self.b.len())..]
            .iter()
            .position(|&x| x == b'\n')
        {
            Some(k) => self.i + k + 1,
            None => self.b.len(),
        };
    }

    /// The next word as `tobj` reads a number (Rust's `f32` parser); `None` if the line has
    /// no more words or the word is not a number.
    fn float(&mut self) -> Option<f32> {
        self.skip_blank();
        if let Some((v, len)) = number(&self.b[self.i..]) {
            let end = self.i + len;
            if self.b.get(end).is_none_or(|&x| is_space(x)) {
                self.i = end;
                return Some(v);
            }
        }
        std::str::from_utf8(self.word()?).ok()?.parse().ok()
    }
}

impl State {
    /// Reads the line at `c`, leaving `c` at the start of the next one.
    fn line(&mut self, c: &mut Cursor) -> Option<()> {
        let start = c.i;
        match c.word() {
            None | Some(b"#") => {}
            Some(b"v") => {
                floats(c, &mut self.pos, 3)?;
                if c.word().is_some() {
                    return None; // a weight or colours: tobj's rules
                }
            }
            Some(b"vt") => floats(c, &mut self.texcoord, 2)?,
            Some(b"vn") => floats(c, &mut self.normal, 3)?,
            Some(b"f") | Some(b"l") => {
                let counts = [
                    self.pos.len() / 3,
                    self.texcoord.len() / 2,
                    self.normal.len() / 3,
                ];
                let before = self.corners.len();
                loop {
                    c.skip_blank();
                    if c.b.get(c.i).is_none_or(|&x| x == b'\n') {
                        break;
                    }
                    self.corners.push(corner(c, counts)?);
                }
                let n = self.corners.len() - before;
                if n == 0 {
                    return None;
                }
                self.arities.push(u32::try_from(n).ok()?);
            }
            Some(b"o") | Some(b"g") => {
                if !self.arities.is_empty() {
                    self.pop_model()?;
                }
                let line = line_text(c.b, start)?;
                let name = line[1..].trim();
                self.name = (!name.is_empty()).then(|| name.to_string());
            }
            Some(b"usemtl") => {
                let (_, name) = line_text(c.b, start)?.split_once(' ')?;
                if name.trim().is_empty() {
                    return None;
                }
            }
            Some(_) => {}
        }
        c.next_line();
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

/// The line starting at byte `start`, without its `\n`, as text (the file is ASCII).
fn line_text(b: &[u8], start: usize) -> Option<&str> {
    let rest = &b[start..];
    let end = rest.iter().position(|&x| x == b'\n').unwrap_or(rest.len());
    std::str::from_utf8(&rest[..end]).ok()
}

/// Exactly `n` numbers from the line onto `out` (`tobj`'s `parse_floatn`: words after them
/// are the caller's).
fn floats(c: &mut Cursor, out: &mut Vec<f32>, n: usize) -> Option<()> {
    for _ in 0..n {
        out.push(c.float()?);
    }
    Some(())
}

/// The finite number at the start of `s` and how many bytes it takes, as Rust's parser reads
/// it (`fast-float2`, the same correctly rounded algorithm); `None` for anything else — no
/// number there, or infinities and NaNs, whose spellings and signs the caller leaves to Rust's
/// parser on the whole word.
#[inline]
fn number(s: &[u8]) -> Option<(f32, usize)> {
    match fast_float2::parse_partial::<f32, _>(s) {
        Ok((v, len)) if v.is_finite() => Some((v, len)),
        _ => None,
    }
}

/// The face vertex at `c` — `v`, `v/vt`, `v//vn` or `v/vt/vn`, read to the end of its word —
/// negative indices relative to `counts` (positions, texture coordinates, normals read so
/// far). Only indices `tobj` would take as they are (1-based, or negative and inside what was
/// read) are accepted here; an index of 0 or one past the start is left to `tobj`, as is any
/// word with another byte in it. Whether an index is below the counts at the end of the
/// object is checked then.
fn corner(c: &mut Cursor, counts: [usize; 3]) -> Option<Corner> {
    let mut out = [MISSING; 3];
    for (k, slot) in out.iter_mut().enumerate() {
        // One part: empty, or `[+-]digits` as `i64::from_str` reads it (at most 12 digits:
        // no OBJ this reader takes has a larger index; it is left to `tobj`).
        let sign = c.b.get(c.i).filter(|&&x| x == b'-' || x == b'+').copied();
        c.i += usize::from(sign.is_some());
        let start = c.i;
        let mut x: i64 = 0;
        while let Some(&d) = c.b.get(c.i).filter(|d| d.is_ascii_digit()) {
            x = x * 10 + i64::from(d - b'0');
            c.i += 1;
            if c.i - start > 12 {
                return None;
            }
        }
        let digits = c.i - start;
        if digits == 0 && sign.is_some() {
            return None; // a sign alone
        }
        if digits > 0 {
            let x = if sign == Some(b'-') { -x } else { x };
            let i = if x < 0 { counts[k] as i64 + x } else { x - 1 };
            if !(0..i64::from(MISSING)).contains(&i) {
                return None;
            }
            *slot = i as u32;
        }
        match c.b.get(c.i) {
            None => return Some(out),
            Some(&x) if is_space(x) => return Some(out),
            Some(b'/') if k < 2 => c.i += 1,
            _ => return None, // a fourth part, or a byte no index has
        }
    }
    None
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
