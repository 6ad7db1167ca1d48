//! The figure generators of SPEC §4: `sphere`, `cube`, `box` ([`cuboid`]), `cylinder`, `cone`,
//! `torus`, `lathe` and `grid`. Owns their placement conventions and parameter checks; knows
//! nothing about files or transforms.
//!
//! Placement (SPEC §4): `sphere`, `cube` and `torus` are centred on the origin, the sphere's
//! poles on ±y and the torus in the xz plane; `cylinder` and `cone` stand on y = 0 around +y;
//! `lathe` revolves `<<radius, y>>` profile points about y. Angles around y start on +x and
//! go towards +z (x = ρ·cos θ, z = ρ·sin θ).
//!
//! Faces (polygons, for `setrefl` and `nbpolygones`): every quad of a sphere, cylinder side,
//! torus, lathe or grid is one face of two triangles, every pole triangle is one face, and a
//! flat cap (cylinder, cone) is one face fanned around its centre. Zero-area triangles (at
//! poles) are dropped. Every argument is checked before anything is allocated: NaN, infinite,
//! zero or negative sizes and counts beyond [`MAX_TRIANGLES`] are errors, never panics.

use crate::{MAX_TRIANGLES, Mesh, MeshError, Tri};
use glam::{Vec2, Vec3};
use std::f64::consts::TAU;

/// Accumulates vertices and triangles, orienting each triangle outward (crate docs) by the
/// normals of its vertices and dropping zero-area ones.
struct Builder {
    mesh: Mesh,
}

impl Builder {
    fn with_capacity(vertices: u64, tris: u64) -> Self {
        Builder {
            mesh: Mesh {
                positions: Vec::with_capacity(vertices as usize),
                normals: Vec::with_capacity(vertices as usize),
                tris: Vec::with_capacity(tris as usize),
                face_count: 0,
            },
        }
    }

    fn vertex(&mut self, p: Vec3, n: Vec3) -> u32 {
        self.mesh.positions.push(p);
        self.mesh.normals.push(n);
        (self.mesh.positions.len() - 1) as u32
    }

    /// Push one triangle of face `face`; returns whether it had an area.
    fn tri(&mut self, a: u32, b: u32, c: u32, face: u32) -> bool {
        let p = |i: u32| self.mesh.positions[i as usize];
        let n = |i: u32| self.mesh.normals[i as usize];
        let g = (p(b) - p(a)).cross(p(c) - p(a));
        if g.length_squared() == 0.0 || !g.is_finite() {
            return false;
        }
        let v = if g.dot(n(a) + n(b) + n(c)) < 0.0 {
            [a, c, b]
        } else {
            [a, b, c]
        };
        self.mesh.tris.push(Tri { v, face });
        true
    }

    /// One polygon given as a fan `v[0], v[1], …` (a triangle, a quad, a cap): one new face
    /// if any of its triangles has an area.
    fn polygon(&mut self, v: &[u32]) {
        let face = self.mesh.face_count + 1;
        let mut any = false;
        for k in 1..v.len().saturating_sub(1) {
            any |= self.tri(v[0], v[k], v[k + 1], face);
        }
        if any {
            self.mesh.face_count = face;
        }
    }

    fn finish(self, generator: &'static str) -> Result<Mesh, MeshError> {
        if self.mesh.tris.is_empty() {
            return Err(MeshError::bad(generator, "the figure has no area"));
        }
        self.mesh.validate().map_err(|e| {
            MeshError::bad(
                generator,
                format!("the sizes overflow single precision ({e})"),
            )
        })?;
        Ok(self.mesh)
    }
}

fn positive(generator: &'static str, name: &str, v: f32) -> Result<f32, MeshError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(MeshError::bad(
            generator,
            format!("{name} must be a positive finite number, not {v}"),
        ))
    }
}

fn finite_vec(generator: &'static str, name: &str, v: Vec3) -> Result<Vec3, MeshError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(MeshError::bad(
            generator,
            format!("{name} has a non-finite component: {v}"),
        ))
    }
}

fn count(generator: &'static str, name: &str, v: u32, min: u32) -> Result<u32, MeshError> {
    if v >= min {
        Ok(v)
    } else {
        Err(MeshError::bad(
            generator,
            format!("{name} must be at least {min}, not {v}"),
        ))
    }
}

fn limit(generator: &'static str, tris: u64) -> Result<(), MeshError> {
    if tris > MAX_TRIANGLES {
        Err(MeshError::TooLarge {
            what: generator.to_string(),
            triangles: tris,
        })
    } else {
        Ok(())
    }
}

/// Unit direction at angle number `j` (may be fractional) of `n` around y.
fn around(j: f64, n: u32) -> (f32, f32) {
    let (s, c) = (TAU * j / f64::from(n)).sin_cos();
    (c as f32, s as f32)
}

/// A UV sphere of `radius` centred on the origin: `slices` meridians (≥ 3), `stacks` bands
/// (≥ 2) from pole +y to pole −y, smooth normals. `slices·stacks` faces,
/// `2·slices·(stacks − 1)` triangles.
pub fn sphere(radius: f32, slices: u32, stacks: u32) -> Result<Mesh, MeshError> {
    const G: &str = "sphere";
    let r = positive(G, "the radius", radius)?;
    let slices = count(G, "the number of slices", slices, 3)?;
    let stacks = count(G, "the number of stacks", stacks, 2)?;
    let (ns, nt) = (u64::from(slices), u64::from(stacks));
    limit(G, 2 * ns * nt)?;
    let mut b = Builder::with_capacity(ns * (nt - 1) + 2, 2 * ns * (nt - 1));
    let north = b.vertex(Vec3::new(0.0, r, 0.0), Vec3::Y);
    let ring0 = north + 1;
    for i in 1..stacks {
        let (sp, cp) = (std::f64::consts::PI * f64::from(i) / f64::from(stacks)).sin_cos();
        for j in 0..slices {
            let (c, s) = around(f64::from(j), slices);
            let n = Vec3::new(sp as f32 * c, cp as f32, sp as f32 * s);
            b.vertex(n * r, n);
        }
    }
    let south = b.vertex(Vec3::new(0.0, -r, 0.0), -Vec3::Y);
    let at = |i: u32, j: u32| ring0 + (i - 1) * slices + j % slices;
    for j in 0..slices {
        b.polygon(&[north, at(1, j + 1), at(1, j)]);
    }
    for i in 1..stacks - 1 {
        for j in 0..slices {
            b.polygon(&[at(i, j), at(i, j + 1), at(i + 1, j + 1), at(i + 1, j)]);
        }
    }
    for j in 0..slices {
        b.polygon(&[south, at(stacks - 1, j), at(stacks - 1, j + 1)]);
    }
    b.finish(G)
}

/// A cube of edge `size` centred on the origin: 6 faces (in the order −x, +x, −y, +y, −z, +z),
/// each a quad of two triangles with its own four vertices and flat normal.
pub fn cube(size: f32) -> Result<Mesh, MeshError> {
    let s = positive("cube", "the size", size)?;
    let h = Vec3::splat(s / 2.0);
    box_mesh("cube", -h, h)
}

/// The language's `box(<<min>>, <<max>>)`: an axis-aligned box between two opposite corners
/// (taken componentwise, so the corners may be given in any order), faces as for [`cube`].
/// A box of zero extent on some axis is an error.
pub fn cuboid(min: Vec3, max: Vec3) -> Result<Mesh, MeshError> {
    const G: &str = "box";
    let a = finite_vec(G, "the first corner", min)?;
    let b = finite_vec(G, "the second corner", max)?;
    let (lo, hi) = (a.min(b), a.max(b));
    let e = hi - lo;
    if !(e.x > 0.0 && e.y > 0.0 && e.z > 0.0) || !e.is_finite() {
        return Err(MeshError::bad(
            G,
            format!("the corners {min} and {max} do not span a box of positive finite size"),
        ));
    }
    box_mesh(G, lo, hi)
}

fn box_mesh(generator: &'static str, lo: Vec3, hi: Vec3) -> Result<Mesh, MeshError> {
    let mut b = Builder::with_capacity(24, 12);
    for axis in 0..3 {
        for side in 0..2 {
            let mut n = Vec3::ZERO;
            n[axis] = if side == 0 { -1.0 } else { 1.0 };
            let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
            let mut corner = |cu: bool, cv: bool| {
                let mut p = if side == 0 { lo } else { hi };
                p[u] = if cu { hi[u] } else { lo[u] };
                p[v] = if cv { hi[v] } else { lo[v] };
                b.vertex(p, n)
            };
            let q = [
                corner(false, false),
                corner(true, false),
                corner(true, true),
                corner(false, true),
            ];
            b.polygon(&q);
        }
    }
    b.finish(generator)
}

/// A closed cylinder standing on y = 0 around +y, up to y = `height`: `slices` (≥ 3) side
/// quads with smooth radial normals, and a flat cap at each end (one face each, fanned around
/// its centre). `slices + 2` faces, `4·slices` triangles.
pub fn cylinder(radius: f32, height: f32, slices: u32) -> Result<Mesh, MeshError> {
    const G: &str = "cylinder";
    let r = positive(G, "the radius", radius)?;
    let h = positive(G, "the height", height)?;
    let slices = count(G, "the number of slices", slices, 3)?;
    let ns = u64::from(slices);
    limit(G, 4 * ns)?;
    let mut b = Builder::with_capacity(4 * ns + 2, 4 * ns);
    let side = b.mesh.positions.len() as u32;
    for j in 0..slices {
        let (c, s) = around(f64::from(j), slices);
        let n = Vec3::new(c, 0.0, s);
        b.vertex(Vec3::new(r * c, 0.0, r * s), n);
        b.vertex(Vec3::new(r * c, h, r * s), n);
    }
    for j in 0..slices {
        let (lo0, hi0) = (side + 2 * j, side + 2 * j + 1);
        let k = (j + 1) % slices;
        let (lo1, hi1) = (side + 2 * k, side + 2 * k + 1);
        b.polygon(&[lo0, hi0, hi1, lo1]);
    }
    disc(&mut b, r, 0.0, -Vec3::Y, slices);
    disc(&mut b, r, h, Vec3::Y, slices);
    b.finish(G)
}

/// A flat disc of radius `r` at height `y` facing `n`, as one face fanned around its centre.
fn disc(b: &mut Builder, r: f32, y: f32, n: Vec3, slices: u32) {
    let centre = b.vertex(Vec3::new(0.0, y, 0.0), n);
    let ring = centre + 1;
    for j in 0..slices {
        let (c, s) = around(f64::from(j), slices);
        b.vertex(Vec3::new(r * c, y, r * s), n);
    }
    let face = b.mesh.face_count + 1;
    for j in 0..slices {
        b.tri(centre, ring + j, ring + (j + 1) % slices, face);
    }
    b.mesh.face_count = face;
}

/// A cone with its base (radius `radius`, one flat face) on y = 0 and its apex at
/// y = `height`: `slices` (≥ 3) side triangles (one face each) with smooth normals (the apex
/// vertex is repeated per slice with the normal of that slice's middle).
/// `slices + 1` faces, `2·slices` triangles.
pub fn cone(radius: f32, height: f32, slices: u32) -> Result<Mesh, MeshError> {
    const G: &str = "cone";
    let r = positive(G, "the radius", radius)?;
    let h = positive(G, "the height", height)?;
    let slices = count(G, "the number of slices", slices, 3)?;
    let ns = u64::from(slices);
    limit(G, 2 * ns)?;
    let mut b = Builder::with_capacity(3 * ns + 1, 2 * ns);
    // The side's normal leans up by the slope: (h·cos θ, r, h·sin θ) normalised.
    let slope = |c: f32, s: f32| Vec3::new(h * c, r, h * s).normalize();
    let base = b.mesh.positions.len() as u32;
    for j in 0..slices {
        let (c, s) = around(f64::from(j), slices);
        b.vertex(Vec3::new(r * c, 0.0, r * s), slope(c, s));
    }
    for j in 0..slices {
        let (c, s) = around(f64::from(j) + 0.5, slices);
        let apex = b.vertex(Vec3::new(0.0, h, 0.0), slope(c, s));
        b.polygon(&[base + j, apex, base + (j + 1) % slices]);
    }
    disc(&mut b, r, 0.0, -Vec3::Y, slices);
    b.finish(G)
}

/// A torus centred on the origin in the xz plane: the tube of radius `minor` follows the
/// circle of radius `major`; `n` (≥ 3) segments around y, `m` (≥ 3) around the tube. `n·m`
/// quad faces, smooth normals (from the tube's centre line).
pub fn torus(major: f32, minor: f32, n: u32, m: u32) -> Result<Mesh, MeshError> {
    const G: &str = "torus";
    let big = positive(G, "the major radius", major)?;
    let small = positive(G, "the minor radius", minor)?;
    let n = count(G, "the number of segments around the axis", n, 3)?;
    let m = count(G, "the number of segments around the tube", m, 3)?;
    let (nn, nm) = (u64::from(n), u64::from(m));
    limit(G, 2 * nn * nm)?;
    let mut b = Builder::with_capacity(nn * nm, 2 * nn * nm);
    for i in 0..n {
        let (c, s) = around(f64::from(i), n);
        let centre = Vec3::new(big * c, 0.0, big * s);
        for j in 0..m {
            let (cp, sp) = around(f64::from(j), m);
            let normal = Vec3::new(cp * c, sp, cp * s);
            b.vertex(centre + normal * small, normal);
        }
    }
    let at = |i: u32, j: u32| (i % n) * m + j % m;
    for i in 0..n {
        for j in 0..m {
            b.polygon(&[at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    b.finish(G)
}

/// Largest angle between two profile segments that is still smoothed over (60°): sharper
/// corners (a vase's foot, a lid's rim) keep a crease, as an artist would expect.
const LATHE_CREASE_COS: f32 = 0.5;

/// A surface of revolution: `profile` points `<<radius, y>>` (radius ≥ 0) revolved about y in
/// `slices` (≥ 3) steps. Each profile segment × slice is one face; points of radius 0 become
/// poles (their quads become triangles). Normals are smooth along the profile except at
/// corners sharper than 60°, and point away from the region enclosed by the profile and the
/// axis whichever way the profile is listed. Repeated points are ignored.
pub fn lathe(profile: &[Vec2], slices: u32) -> Result<Mesh, MeshError> {
    const G: &str = "lathe";
    let slices = count(G, "the number of slices", slices, 3)?;
    if let Some((i, p)) = profile
        .iter()
        .enumerate()
        .find(|(_, p)| !p.is_finite() || p.x < 0.0)
    {
        return Err(MeshError::bad(
            G,
            format!(
                "profile point {} is <<{}, {}>>: radii must be finite and not negative",
                i + 1,
                p.x,
                p.y
            ),
        ));
    }
    let mut pts: Vec<Vec2> = Vec::with_capacity(profile.len());
    for &p in profile {
        if pts.last() != Some(&p) {
            pts.push(p);
        }
    }
    if pts.len() < 2 {
        return Err(MeshError::bad(
            G,
            "the profile needs at least two distinct points",
        ));
    }
    let ns = u64::from(slices);
    limit(G, 2 * ns * (pts.len() as u64 - 1))?;
    // Orientation: the signed area of the profile closed along the axis (shoelace).
    let mut closed = pts.clone();
    closed.push(Vec2::new(0.0, pts[pts.len() - 1].y));
    closed.push(Vec2::new(0.0, pts[0].y));
    let area2: f64 = (0..closed.len())
        .map(|i| {
            let (a, b) = (closed[i], closed[(i + 1) % closed.len()]);
            f64::from(a.x) * f64::from(b.y) - f64::from(b.x) * f64::from(a.y)
        })
        .sum();
    let orient = if area2 < 0.0 { -1.0 } else { 1.0 };
    // Outward 2-D normal (radial, axial) of each segment; None for a segment on the axis.
    let seg: Vec<Option<Vec2>> = pts
        .windows(2)
        .map(|w| {
            let d = w[1] - w[0];
            (w[0].x > 0.0 || w[1].x > 0.0).then(|| (Vec2::new(d.y, -d.x) * orient).normalize())
        })
        .collect();
    let joint = |own: Vec2, other: Option<&Option<Vec2>>| match other {
        Some(Some(o)) if o.dot(own) >= LATHE_CREASE_COS => (own + *o).normalize(),
        _ => own,
    };
    let mut b = Builder::with_capacity(2 * ns * pts.len() as u64, 2 * ns * (pts.len() as u64 - 1));
    // The ring ending the previous segment: (2-D normal, first vertex), reused when the next
    // segment starts with the same normal.
    let mut last: Option<(usize, Vec2, u32)> = None;
    let ring = |b: &mut Builder, k: usize, n2: Vec2, last: &Option<(usize, Vec2, u32)>| {
        if let Some((lk, ln, base)) = *last {
            if lk == k && ln == n2 {
                return base;
            }
        }
        let p = pts[k];
        let pole = p.x == 0.0;
        let base = b.mesh.positions.len() as u32;
        for j in 0..slices {
            let (c, s) = around(f64::from(j) + if pole { 0.5 } else { 0.0 }, slices);
            let n = Vec3::new(n2.x * c, n2.y, n2.x * s);
            b.vertex(Vec3::new(p.x * c, p.y, p.x * s), n);
        }
        base
    };
    for (k, own) in seg.iter().enumerate() {
        let Some(own) = *own else { continue };
        let n_start = joint(own, k.checked_sub(1).and_then(|i| seg.get(i)));
        let n_end = joint(own, seg.get(k + 1));
        let s0 = ring(&mut b, k, n_start, &last);
        let e0 = ring(&mut b, k + 1, n_end, &None);
        last = Some((k + 1, n_end, e0));
        let (start_pole, end_pole) = (pts[k].x == 0.0, pts[k + 1].x == 0.0);
        for j in 0..slices {
            let j1 = (j + 1) % slices;
            if start_pole {
                b.polygon(&[s0 + j, e0 + j1, e0 + j]);
            } else if end_pole {
                b.polygon(&[s0 + j, s0 + j1, e0 + j]);
            } else {
                b.polygon(&[s0 + j, s0 + j1, e0 + j1, e0 + j]);
            }
        }
    }
    b.finish(G)
}

/// A flat patch `origin + [0,1]·u + [0,1]·v` cut into `nu × nv` (each ≥ 1) quad faces, its
/// normal `u × v` normalised. `u` and `v` must not be parallel.
pub fn grid(origin: Vec3, u: Vec3, v: Vec3, nu: u32, nv: u32) -> Result<Mesh, MeshError> {
    const G: &str = "grid";
    let o = finite_vec(G, "the origin", origin)?;
    let u = finite_vec(G, "the u edge", u)?;
    let v = finite_vec(G, "the v edge", v)?;
    let nu = count(G, "the number of u steps", nu, 1)?;
    let nv = count(G, "the number of v steps", nv, 1)?;
    let (au, av) = (u64::from(nu), u64::from(nv));
    limit(G, 2 * au * av)?;
    let n = u.cross(v).normalize_or_zero();
    if n == Vec3::ZERO || !n.is_finite() {
        return Err(MeshError::bad(
            G,
            format!("the edges {u} and {v} do not span a plane"),
        ));
    }
    let mut b = Builder::with_capacity((au + 1) * (av + 1), 2 * au * av);
    for j in 0..=nv {
        for i in 0..=nu {
            let p = o + u * (i as f32 / nu as f32) + v * (j as f32 / nv as f32);
            b.vertex(p, n);
        }
    }
    let at = |i: u32, j: u32| j * (nu + 1) + i;
    for j in 0..nv {
        for i in 0..nu {
            b.polygon(&[at(i, j), at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]);
        }
    }
    b.finish(G)
}
