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
    limit(G, 2u64.saturating_mul(ns).saturating_mul(nt))?;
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
    if !(e.x > 0.0 && e.y > 0.0 && e.z > 0.0 && e.is_finite()) {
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
    limit(G, 2u64.saturating_mul(nn).saturating_mul(nm))?;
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
    limit(
        G,
        2u64.saturating_mul(ns).saturating_mul(pts.len() as u64 - 1),
    )?;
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
        if let Some((lk, ln, base)) = *last
            && lk == k
            && ln == n2
        {
            return base;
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
    limit(G, 2u64.saturating_mul(au).saturating_mul(av))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Checks every generator promises: valid, unit normals, each triangle wound so that its
    /// geometric normal agrees with its vertex normals.
    fn check(m: &Mesh) {
        m.validate().expect("valid");
        for n in &m.normals {
            assert!((n.length() - 1.0).abs() < 1e-5, "normal {n}");
        }
        for t in &m.tris {
            let [a, b, c] = t.v.map(|i| m.positions[i as usize]);
            let g = (b - a).cross(c - a);
            assert!(g.length() > 0.0, "zero-area triangle kept");
            for &i in &t.v {
                assert!(
                    g.dot(m.normals[i as usize]) > 0.0,
                    "triangle {t:?} winds against its normals"
                );
            }
        }
        let mut faces: Vec<u32> = m.tris.iter().map(|t| t.face).collect();
        faces.dedup();
        assert_eq!(
            faces,
            (1..=m.face_count).collect::<Vec<_>>(),
            "faces consecutive"
        );
    }

    /// Signed volume Σ a·(b×c)/6: positive for a closed surface wound outward.
    fn volume(m: &Mesh) -> f64 {
        m.tris
            .iter()
            .map(|t| {
                let [a, b, c] = t.v.map(|i| m.positions[i as usize].as_dvec3());
                a.dot(b.cross(c)) / 6.0
            })
            .sum()
    }

    fn close(a: Vec3, b: Vec3) -> bool {
        (a - b).abs().max_element() < 1e-5
    }

    #[test]
    fn sphere_counts_normals_bounds() {
        let m = sphere(2.0, 8, 4).unwrap();
        check(&m);
        assert_eq!(m.face_count, 32);
        assert_eq!(m.tris.len(), 48);
        for (n, p) in m.normals.iter().zip(&m.positions) {
            assert!((p.length() - 2.0).abs() < 1e-5);
            assert!(close(*n, *p / 2.0), "normal {n} at {p}");
        }
        let (lo, hi) = m.bounds().unwrap();
        assert_eq!(lo.y, -2.0);
        assert_eq!(hi.y, 2.0);
        assert!((hi.x - 2.0).abs() < 1e-6 && lo.x > -2.0 - 1e-6);
        let e = m.extrema();
        assert_eq!(e[3], Vec3::new(0.0, 2.0, 0.0), "north pole is ymax");
        let m = sphere(1.0, 64, 32).unwrap();
        let v = volume(&m);
        assert!((v - 4.0 / 3.0 * std::f64::consts::PI).abs() < 0.02, "{v}");
        let m = sphere(1.0, 3, 2).unwrap();
        check(&m);
        assert_eq!((m.face_count, m.tris.len()), (6, 6));
    }

    #[test]
    fn cube_and_box() {
        let m = cube(2.0).unwrap();
        check(&m);
        assert_eq!((m.face_count, m.tris.len(), m.positions.len()), (6, 12, 24));
        assert_eq!(m.bounds(), Some((Vec3::splat(-1.0), Vec3::splat(1.0))));
        assert!((volume(&m) - 8.0).abs() < 1e-9);
        for (n, p) in m.normals.iter().zip(&m.positions) {
            assert!(n.dot(*p) > 0.0);
            assert_eq!(n.abs().max_element(), 1.0, "flat axis normal");
        }
        for f in 1..=6 {
            assert_eq!(m.tris.iter().filter(|t| t.face == f).count(), 2);
        }
        let (a, b) = (Vec3::new(1.0, 2.0, 3.0), Vec3::new(4.0, 6.0, 8.0));
        let m = cuboid(a, b).unwrap();
        check(&m);
        assert_eq!(m.bounds(), Some((a, b)));
        assert!((volume(&m) - 60.0).abs() < 1e-6);
        let m2 = cuboid(Vec3::new(4.0, 2.0, 8.0), Vec3::new(1.0, 6.0, 3.0)).unwrap();
        assert_eq!(m2.bounds(), Some((a, b)), "corners in any order");
    }

    #[test]
    fn cylinder_and_cone() {
        let m = cylinder(1.5, 3.0, 16).unwrap();
        check(&m);
        assert_eq!((m.face_count, m.tris.len()), (18, 64));
        let (lo, hi) = m.bounds().unwrap();
        assert_eq!((lo.y, hi.y), (0.0, 3.0));
        assert!((hi.x - 1.5).abs() < 1e-6 && (lo.x + 1.5).abs() < 1e-6);
        let c = Vec3::new(0.0, 1.5, 0.0);
        for (n, p) in m.normals.iter().zip(&m.positions) {
            assert!(n.dot(*p - c) > 0.0);
        }
        let v = volume(&m);
        let want = std::f64::consts::PI * 1.5 * 1.5 * 3.0;
        assert!(v > 0.0 && (v - want).abs() / want < 0.03, "{v}");
        // The side normals are horizontal, the caps' vertical.
        assert!(m.normals.iter().all(|n| n.y == 0.0 || n.y.abs() == 1.0));

        let m = cone(1.0, 2.0, 12).unwrap();
        check(&m);
        assert_eq!((m.face_count, m.tris.len()), (13, 24));
        let (lo, hi) = m.bounds().unwrap();
        assert_eq!((lo.y, hi.y), (0.0, 2.0));
        let c = Vec3::new(0.0, 0.5, 0.0);
        for (n, p) in m.normals.iter().zip(&m.positions) {
            assert!(n.dot(*p - c) > 0.0);
        }
        assert!(volume(&m) > 0.0);
        // Side normals lean up by the slope: n·(h, r) direction in the meridian plane.
        let side = m.normals[0];
        assert!(close(side, Vec3::new(2.0, 1.0, 0.0).normalize()), "{side}");
    }

    #[test]
    fn torus_counts_and_outward() {
        let m = torus(3.0, 1.0, 8, 8).unwrap();
        check(&m);
        assert_eq!((m.face_count, m.tris.len()), (64, 128));
        for (n, p) in m.normals.iter().zip(&m.positions) {
            let ring = Vec3::new(p.x, 0.0, p.z).normalize() * 3.0;
            assert!(n.dot(*p - ring) > 0.0);
            assert!(((*p - ring).length() - 1.0).abs() < 1e-5);
        }
        let (lo, hi) = m.bounds().unwrap();
        assert_eq!((lo.y, hi.y), (-1.0, 1.0));
        assert!((hi.x - 4.0).abs() < 1e-6);
        assert!(volume(&m) > 0.0);
    }

    #[test]
    fn lathe_vase_and_orientation() {
        let p: Vec<Vec2> = [
            (0.0, 0.0),
            (15.0, 0.0),
            (25.0, 20.0),
            (20.0, 50.0),
            (12.0, 70.0),
            (16.0, 90.0),
        ]
        .iter()
        .map(|&(r, y)| Vec2::new(r, y))
        .collect();
        let m = lathe(&p, 64).unwrap();
        check(&m);
        assert_eq!(m.face_count, 5 * 64);
        assert_eq!(m.tris.len(), 64 + 4 * 128);
        let (lo, hi) = m.bounds().unwrap();
        assert_eq!((lo.y, hi.y), (0.0, 90.0));
        assert!((hi.x - 25.0).abs() < 1e-4);
        // The foot is flat (a crease at the rim) and faces down.
        assert!(
            m.tris
                .iter()
                .take(64)
                .all(|t| t.v.iter().all(|&i| m.normals[i as usize] == Vec3::NEG_Y))
        );
        // The side at the widest point faces out.
        let (i, _) = m
            .positions
            .iter()
            .enumerate()
            .filter(|(_, q)| q.y == 20.0)
            .max_by(|a, b| a.1.x.total_cmp(&b.1.x))
            .unwrap();
        assert!(m.normals[i].x > 0.5);
        // The same profile listed top to bottom gives the same outward normals.
        let rev: Vec<Vec2> = p.iter().rev().copied().collect();
        let r = lathe(&rev, 64).unwrap();
        check(&r);
        let n_at = |m: &Mesh, y: f32| {
            let i = m
                .positions
                .iter()
                .position(|q| q.y == y && q.z == 0.0 && q.x > 0.0)
                .unwrap();
            m.normals[i]
        };
        assert!(close(n_at(&m, 50.0), n_at(&r, 50.0)));
        // A closed profile gives a closed, outward solid.
        let sq: Vec<Vec2> = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
            .iter()
            .map(|&(r, y)| Vec2::new(r, y))
            .collect();
        let m = lathe(&sq, 64).unwrap();
        check(&m);
        let v = volume(&m);
        assert!((v - std::f64::consts::PI).abs() < 0.01, "{v}");
        // Points on the axis between two poles (a degenerate segment) are skipped.
        let m = lathe(
            &[
                Vec2::new(0.0, 0.0),
                Vec2::new(0.0, 1.0),
                Vec2::new(1.0, 1.0),
            ],
            8,
        )
        .unwrap();
        check(&m);
        assert_eq!((m.face_count, m.tris.len()), (8, 8));
        // Repeated points are ignored.
        let m = lathe(
            &[
                Vec2::new(1.0, 0.0),
                Vec2::new(1.0, 0.0),
                Vec2::new(1.0, 1.0),
            ],
            8,
        )
        .unwrap();
        assert_eq!(m.face_count, 8);
    }

    #[test]
    fn grid_patch() {
        let m = grid(
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, 3.0),
            3,
            2,
        )
        .unwrap();
        check(&m);
        assert_eq!((m.face_count, m.tris.len(), m.positions.len()), (6, 12, 12));
        assert_eq!(
            m.bounds(),
            Some((Vec3::new(1.0, 0.0, 0.0), Vec3::new(3.0, 0.0, 3.0)))
        );
        assert!(
            m.normals.iter().all(|&n| n == Vec3::NEG_Y),
            "u × v = x × z = −y"
        );
    }

    #[test]
    fn bad_parameters_are_errors() {
        let nan = f32::NAN;
        let inf = f32::INFINITY;
        for r in [nan, inf, -1.0, 0.0] {
            assert!(sphere(r, 8, 4).is_err());
            assert!(cube(r).is_err());
            assert!(cylinder(r, 1.0, 8).is_err());
            assert!(cylinder(1.0, r, 8).is_err());
            assert!(cone(r, 1.0, 8).is_err());
            assert!(cone(1.0, r, 8).is_err());
            assert!(torus(r, 1.0, 8, 8).is_err());
            assert!(torus(3.0, r, 8, 8).is_err());
            assert!(lathe(&[Vec2::new(1.0, 0.0), Vec2::new(r, 1.0)], 8).is_err() || r == 0.0);
        }
        assert!(sphere(1.0, 2, 4).is_err());
        assert!(sphere(1.0, 8, 1).is_err());
        assert!(cylinder(1.0, 1.0, 0).is_err());
        assert!(torus(1.0, 1.0, 2, 8).is_err());
        assert!(grid(Vec3::ZERO, Vec3::X, Vec3::Z, 0, 1).is_err());
        assert!(
            grid(Vec3::ZERO, Vec3::X, Vec3::X * 2.0, 1, 1).is_err(),
            "parallel edges"
        );
        assert!(grid(Vec3::NAN, Vec3::X, Vec3::Z, 1, 1).is_err());
        assert!(
            cuboid(Vec3::ZERO, Vec3::new(1.0, 0.0, 1.0)).is_err(),
            "flat box"
        );
        assert!(cuboid(Vec3::ZERO, Vec3::splat(inf)).is_err());
        assert!(
            cuboid(Vec3::splat(-3e38), Vec3::splat(3e38)).is_err(),
            "extent overflows"
        );
        assert!(lathe(&[Vec2::new(1.0, 0.0)], 8).is_err());
        assert!(lathe(&[], 8).is_err());
        assert!(
            lathe(&[Vec2::new(0.0, 0.0), Vec2::new(0.0, 1.0)], 8).is_err(),
            "no area"
        );
        assert!(lathe(&[Vec2::new(-1.0, 0.0), Vec2::new(1.0, 1.0)], 8).is_err());
        // Absurd counts are refused before allocating.
        let big = u32::MAX;
        for e in [
            sphere(1.0, big, big).unwrap_err(),
            cylinder(1.0, 1.0, big).unwrap_err(),
            cone(1.0, 1.0, big).unwrap_err(),
            torus(2.0, 1.0, big, 3).unwrap_err(),
            grid(Vec3::ZERO, Vec3::X, Vec3::Z, big, big).unwrap_err(),
            lathe(&[Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0)], big).unwrap_err(),
        ] {
            assert!(matches!(e, MeshError::TooLarge { .. }), "{e:?}");
            assert!(e.to_string().contains("limit"), "{e}");
        }
        assert!(
            sphere(1.0, 2048, 1024).is_ok(),
            "exactly 2^22 triangles is allowed"
        );
        let e = sphere(-1.0, 8, 4).unwrap_err();
        assert_eq!(
            e.to_string(),
            "sphere: the radius must be a positive finite number, not -1"
        );
    }
}
