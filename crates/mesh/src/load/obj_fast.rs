//! A fast reader for the OBJ files `tobj` reads without trouble: it gives exactly the mesh
//! that [`super::from_obj::meshes_of`] builds from the `tobj::Model`s of
//! `tobj::load_obj_buf` under `from_obj`'s options (`single_index`, no triangulation, points
//! and lines ignored), bit for bit, without building those models — or `None`, and then the
//! caller parses the file with `tobj`, so every error, and every construct this reader does not
//! take (a `v` with a weight or colours, an index of 0 or out of range, a non-ASCII byte, a
//! bad number, an empty `usemtl`, an empty face, more than [`MAX_TRIANGLES`] triangles), is
//! the `tobj` path's own, message for message. Knows nothing about scenes or files.
//!
//! What it reproduces of `tobj` 4.0 (`parse_obj_line`, `export_faces`) and of `meshes_of`,
//! all tested against them (`tests.rs`: generated, named, random and mutated files, the model
//! fuzz corpus and every OBJ in the repository):
//! - lines split at `\n`, words at Unicode's ASCII white space (`split_whitespace`: space,
//!   tab, LF, VT, FF, CR); a first word `#` or none skips the line, an unknown one is ignored;
//!   there are no line continuations (a `\` is a word, as in `tobj`);
//! - `v x y z` (exactly three words), `vt u v`, `vn x y z` (`tobj` ignores words after the
//!   second and third), numbers by Rust's `f32` parser (bit for bit: by `fast-float2`, or
//!   Rust's own);
//! - `f` and `l` alike: one to three `/`-separated parts a vertex, an empty part missing, a
//!   negative index relative to the counts read so far; one or two vertices make a point or a
//!   line (ignored, but they still count as faces when an `o` or `g` ends an object);
//! - `o` and `g` end the current object if it has faces; each object's vertices are the
//!   distinct (v, vt, vn) triples in order of first use, numbered as each face is read, the
//!   face fanned into triangles from its first vertex there and then; a vertex's position and
//!   normal are copied when it is first used, or, if the file gives them after the face, when
//!   the object ends — every index is checked against the counts read by then, as `tobj` does;
//! - each object is one part (its normals the file's, normalised, if every vertex has a
//!   usable one, else computed smooth as `fill_normals` does), the parts merged;
//! - `usemtl NAME` changes nothing (no material is ever loaded), `mtllib` opens nothing.
//!
//! Memory: the file's positions and normals (12 bytes each), the mesh being built (at most
//! [`MAX_TRIANGLES`] triangles, so at most three times as many vertices), 16 bytes a position
//! read for the vertex numbering; no hash table unless a position is used with two different
//! (vt, vn) pairs in one object or named before the file gives it. A position index past what
//! the file's length can hold, or more than [`MAX_TRIANGLES`] triangles, is left to `tobj`
//! (which refuses it) before anything grows.

use crate::{MAX_TRIANGLES, Mesh, Tri};
use glam::Vec3;
use std::collections::HashMap;

/// The mesh [`super::from_obj::meshes_of`] builds from `tobj`'s models of `bytes`, or `None`
/// where `tobj` must read the file (see the module doc).
pub(super) fn parse(bytes: &[u8]) -> Option<Mesh> {
    if !bytes.is_ascii() {
        return None;
    }
    let mut st = State::default();
    // One pass over the bytes: each line is read where it stands (no line or word is copied
    // or split out first), numbers and indices as their digits go by, faces numbered and
    // fanned as they are read.
    let mut c = Cursor { b: bytes, i: 0 };
    loop {
        st.line(&mut c)?;
        if c.i >= bytes.len() {
            break;
        }
    }
    st.end_object()?;
    // One object (the usual file) is the mesh itself: merging it would copy every buffer to
    // give the same values.
    if st.parts.len() == 1 {
        return st.parts.pop();
    }
    let refs: Vec<&Mesh> = st.parts.iter().collect();
    Some(Mesh::merge(&refs))
}

/// A face vertex: (v, vt, vn), [`MISSING`] where a part is empty or absent.
type Corner = [u32; 3];
const MISSING: u32 = u32::MAX;

#[derive(Default)]
struct State {
    /// The file's `v` and `vn` so far, and how many `vt` (whose values no mesh keeps).
    pos: Vec<Vec3>,
    normal: Vec<Vec3>,
    texcoords: usize,
    /// The meshes of the objects ended so far (`meshes_of`'s parts).
    parts: Vec<Mesh>,
    object: Object,
    dedup: Dedup,
    /// Triangles of the file so far, against [`MAX_TRIANGLES`].
    triangles: u64,
}

/// The object being read: its vertices — the distinct corners in order of first use,
/// `tobj`'s `single_index` numbering — and its faces, fanned from their first vertex.
struct Object {
    /// Whether it has a face line, points and lines included: `tobj` ends an object at an
    /// `o` or `g` only then.
    any_face: bool,
    positions: Vec<Vec3>,
    /// The vertices' normals through `normalize_or_zero`, while every vertex names one.
    normals: Vec<Vec3>,
    every_normal: bool,
    /// The vertices (index, corner) with a part the file gives after their face.
    later: Vec<(u32, Corner)>,
    tris: Vec<Tri>,
    face_count: u32,
}

impl Default for Object {
    fn default() -> Object {
        Object {
            any_face: false,
            positions: Vec::new(),
            normals: Vec::new(),
            every_normal: true,
            later: Vec::new(),
            tris: Vec::new(),
            face_count: 0,
        }
    }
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
    #[inline]
    fn float(&mut self) -> Option<f32> {
        self.skip_blank();
        let rest = &self.b[self.i..];
        if let Some((v, len)) = number(rest)
            && rest.get(len).is_none_or(|&x| is_space(x))
        {
            self.i += len;
            return Some(v);
        }
        self.float_word()
    }

    /// [`Cursor::float`] for what [`number`] does not read whole: Rust's parser on the word.
    #[cold]
    fn float_word(&mut self) -> Option<f32> {
        std::str::from_utf8(self.word()?).ok()?.parse().ok()
    }

    /// The first word of a line, as [`Cursor::word`] reads it, seen directly for the usual
    /// `v`, `vn` and `f`.
    #[inline]
    fn keyword(&mut self) -> Option<&'a [u8]> {
        let rest = &self.b[self.i..];
        let len = match rest {
            [b'v' | b'f', x, ..] if is_space(*x) => 1,
            [b'v', b'n', x, ..] if is_space(*x) => 2,
            _ => return self.word(),
        };
        self.i += len;
        Some(&rest[..len])
    }
}

impl State {
    /// Reads the line at `c`, leaving `c` at the start of the next one.
    fn line(&mut self, c: &mut Cursor) -> Option<()> {
        let start = c.i;
        match c.keyword() {
            None | Some(b"#") => {}
            Some(b"v") => {
                self.pos.push(vec3(c)?);
                if c.word().is_some() {
                    return None; // a weight or colours: tobj's rules
                }
            }
            Some(b"vt") => {
                // `tobj` keeps two numbers and ignores the rest; the mesh keeps none.
                c.float()?;
                c.float()?;
                self.texcoords += 1;
            }
            Some(b"vn") => self.normal.push(vec3(c)?),
            Some(b"f") | Some(b"l") => self.face_line(c)?,
            Some(b"o") | Some(b"g") => {
                if self.object.any_face {
                    self.end_object()?;
                }
                // The name is `tobj`'s model name, which only its own path's messages use.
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

    /// An `f` or `l` line: one face of three or more vertices, numbered and fanned into
    /// triangles from its first vertex; a point or a line (one or two) only counts as a face
    /// line of the object.
    fn face_line(&mut self, c: &mut Cursor) -> Option<()> {
        let counts = [self.pos.len(), self.texcoords, self.normal.len()];
        // No position index can reach this: the file has fewer `v` lines (`tobj` refuses it).
        let bound = c.b.len() / 8 + 1;
        // The first two corners wait for a third to make the line a face: points and lines
        // number no vertices.
        let mut waiting = [[MISSING; 3]; 2];
        let (mut n, mut first, mut prev) = (0, 0, 0);
        loop {
            c.skip_blank();
            if c.b.get(c.i).is_none_or(|&x| x == b'\n') {
                break;
            }
            let corner = corner(c, counts)?;
            if n < 2 {
                waiting[n] = corner;
            } else {
                if n == 2 {
                    self.object.face_count += 1;
                    first = self.vertex(waiting[0], bound)?;
                    prev = self.vertex(waiting[1], bound)?;
                }
                self.triangles += 1;
                if self.triangles > MAX_TRIANGLES {
                    return None; // `tobj` reads it, and the loader refuses it by its count
                }
                let v = self.vertex(corner, bound)?;
                self.object.tris.push(Tri {
                    v: [first, prev, v],
                    face: self.object.face_count,
                });
                prev = v;
            }
            n += 1;
        }
        if n == 0 {
            return None;
        }
        self.object.any_face = true;
        Some(())
    }

    /// The object's vertex index of a face's corner, a new vertex if it is the first use;
    /// `None` for a position at or past `bound`, more than the file can hold.
    #[inline]
    fn vertex(&mut self, corner: Corner, bound: usize) -> Option<u32> {
        let obj = &mut self.object;
        let [v, t, n] = corner;
        if v as usize >= bound {
            return None;
        }
        let next = u32::try_from(obj.positions.len()).ok()?;
        let (index, new) = self.dedup.index(corner, next, self.pos.len());
        if !new {
            return Some(index);
        }
        if n == MISSING {
            obj.every_normal = false;
        }
        let read = (v as usize) < self.pos.len()
            && (t == MISSING || (t as usize) < self.texcoords)
            && (n == MISSING || (n as usize) < self.normal.len());
        if read {
            obj.positions.push(self.pos[v as usize]);
            if obj.every_normal {
                obj.normals
                    .push(self.normal[n as usize].normalize_or_zero());
            }
        } else {
            // A part the file gives after the face: filled when the object ends.
            obj.positions.push(Vec3::ZERO);
            if obj.every_normal {
                obj.normals.push(Vec3::ZERO);
            }
            obj.later.push((index, corner));
        }
        Some(index)
    }

    /// `tobj`'s `export_faces` and `meshes_of` for the current object: the vertices whose
    /// parts came after their face filled, every index checked against what was read by now
    /// (as `tobj` checks them), the normals filled (the file's if every vertex has a usable
    /// one); then a fresh object.
    fn end_object(&mut self) -> Option<()> {
        let mut obj = std::mem::take(&mut self.object);
        self.dedup.next_object();
        for &(k, [v, t, n]) in &obj.later {
            obj.positions[k as usize] = *self.pos.get(v as usize)?;
            if self.texcoords > 0 && t != MISSING && t as usize >= self.texcoords {
                return None;
            }
            if n != MISSING {
                // `tobj` gives no normals if the file has none (then the loader computes
                // them), else the normals of the vertices that name one.
                if self.normal.is_empty() {
                    obj.every_normal = false;
                } else {
                    let n = *self.normal.get(n as usize)?;
                    if obj.every_normal {
                        obj.normals[k as usize] = n.normalize_or_zero();
                    }
                }
            }
        }
        // The loader uses the file's normals only if every vertex has one.
        let given = (obj.every_normal && !obj.positions.is_empty()).then_some(obj.normals);
        let mut mesh = Mesh {
            positions: obj.positions,
            normals: Vec::new(),
            tris: obj.tris,
            face_count: obj.face_count,
        };
        super::fill_normalised(&mut mesh, given);
        self.parts.push(mesh);
        Some(())
    }
}

/// Three numbers (`tobj`'s `parse_floatn`: words after them are the caller's).
fn vec3(c: &mut Cursor) -> Option<Vec3> {
    Some(Vec3::new(c.float()?, c.float()?, c.float()?))
}

/// The line starting at byte `start`, without its `\n`, as text (the file is ASCII).
fn line_text(b: &[u8], start: usize) -> Option<&str> {
    let rest = &b[start..];
    let end = rest.iter().position(|&x| x == b'\n').unwrap_or(rest.len());
    std::str::from_utf8(&rest[..end]).ok()
}

/// The finite number at the start of `s` and how many bytes it takes, as Rust's parser reads
/// it (`fast-float2`, the same correctly rounded algorithm); `None`
/// for anything else — no number there, or infinities and NaNs, whose spellings and signs the
/// caller leaves to Rust's parser on the whole word.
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
    let (b, mut i) = (c.b, c.i);
    let mut out = [MISSING; 3];
    for (k, slot) in out.iter_mut().enumerate() {
        // One part: empty, or `[+-]digits` as `i64::from_str` reads it (at most 12 digits:
        // no OBJ this reader takes has a larger index; it is left to `tobj`).
        let first = b.get(i).copied();
        let signed = first == Some(b'-') || first == Some(b'+');
        i += usize::from(signed);
        let start = i;
        let mut x: i64 = 0;
        while let Some(&d) = b.get(i) {
            let d = d.wrapping_sub(b'0');
            if d > 9 {
                break;
            }
            // Wrapping only past 18 digits, which are refused below.
            x = x.wrapping_mul(10).wrapping_add(i64::from(d));
            i += 1;
        }
        let digits = i - start;
        if digits > 12 || (digits == 0 && signed) {
            return None; // too long for this reader, or a sign alone
        }
        if digits > 0 {
            // `-0` is `0`: refused, as `tobj` refuses it.
            let x = if first == Some(b'-') { -x } else { x };
            let i = if x < 0 { counts[k] as i64 + x } else { x - 1 };
            if !(0..i64::from(MISSING)).contains(&i) {
                return None;
            }
            *slot = i as u32;
        }
        match b.get(i) {
            Some(b'/') if k < 2 => i += 1,
            Some(&x) if !is_space(x) => return None, // a fourth part, or a byte no index has
            _ => {
                c.i = i;
                return Some(out);
            }
        }
    }
    None
}

/// The vertex numbering of one object: the distinct corners in order of first use. The first
/// (vt, vn) seen with each position is kept in arrays indexed by position (stamped with the
/// object, so nothing is cleared between objects, and grown as faces name positions, never
/// past those read); only a position used with a second pair, or named before the file gives
/// it, goes to a hash table (std's, keyed randomly: crafted files cannot make it slow).
#[derive(Default)]
struct Dedup {
    /// Objects ended so far; the current one's stamp is one more (so 0 is no object's).
    ended: u32,
    stamp: Vec<u32>,
    first: Vec<(u32, u32, u32)>,
    extra: HashMap<Corner, u32>,
}

impl Dedup {
    fn next_object(&mut self) {
        self.ended += 1;
        if self.ended == u32::MAX {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.ended = 0;
        }
        self.extra = HashMap::new();
    }

    /// The vertex index of `c` and whether it is new (then `next` is its index); `read` is
    /// the number of positions read so far, which bounds the arrays: a corner whose position
    /// comes later in the file is numbered by the hash table alone.
    fn index(&mut self, c: Corner, next: u32, read: usize) -> (u32, bool) {
        let v = c[0] as usize;
        if v >= self.stamp.len() {
            if v >= read {
                return self.in_table(c, next);
            }
            let len = (v + 1).max(self.stamp.len() * 2).min(read);
            self.stamp.resize(len, 0);
            self.first.resize(len, (0, 0, 0));
        }
        let object = self.ended + 1;
        if self.stamp[v] != object {
            // The first pair seen with this position — unless the table numbered the corner
            // while its position was still to come.
            let earlier = (!self.extra.is_empty())
                .then(|| self.extra.get(&c).copied())
                .flatten();
            self.stamp[v] = object;
            let (i, new) = earlier.map_or((next, true), |i| (i, false));
            self.first[v] = (c[1], c[2], i);
            return (i, new);
        }
        let (vt, vn, i) = self.first[v];
        if (vt, vn) == (c[1], c[2]) {
            return (i, false);
        }
        self.in_table(c, next)
    }

    fn in_table(&mut self, c: Corner, next: u32) -> (u32, bool) {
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
