//! Triangle setup, done once per frame: the surface table (one index per triangle of every
//! figure, in (figure, triangle) order, each surface derived from the scene's mesh when it is
//! asked for, [`Surfs`]), near-plane clipping in camera space, projection to raster space,
//! edge equations and the binning of the surfaces into bands of rows of the rendered region
//! by the pieces they project to. Neither the pieces nor the surfaces are kept: a band
//! projects its surfaces again when it is drawn ([`Setup::band_pieces`]), with their depth
//! planes. Knows nothing about samples, fragments or shading.
//!
//! Projection always uses the full frame's view; a region only decides which bands exist
//! and which pieces each band lists, never where a piece lies.

use crate::region::Region;
use crate::view::View;
use glam::{DVec2, Vec3};
use soltex_scene::{Figure, Scene};

/// One world-space triangle of one figure, as [`Surfs`] derives it from the scene's mesh.
/// Its index in the surface table orders ties: surfaces are numbered by (figure, triangle),
/// so comparing indices compares (figure, triangle).
#[derive(Clone, Copy, Debug, Default)]
pub struct Surf {
    pub fig: u32,
    pub face: u32,
    pub p0: Vec3,
    pub e1: Vec3,
    pub e2: Vec3,
    /// Unit geometric normal (`e1 × e2` normalised) and the plane offset `ng · p0`.
    pub ng: Vec3,
    pub plane_d: f32,
    pub normals: [Vec3; 3],
}

/// The part of a [`Surf`] that projection and depth need: no vertex normals.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Geom {
    pub p0: Vec3,
    pub e1: Vec3,
    pub e2: Vec3,
    pub ng: Vec3,
    pub plane_d: f32,
}

/// The corner and edges of a triangle, all that projection reads ([`pieces`]).
#[derive(Clone, Copy, Debug)]
struct Edges {
    p0: Vec3,
    e1: Vec3,
    e2: Vec3,
    /// `e1 × e2` (for [`Geom::from_edges`]).
    c: Vec3,
}

impl Edges {
    /// [`Geom::new`]'s edges, under the same conditions, without the normal and plane (the
    /// binning needs neither): `c.length()` is `c.dot(c).sqrt()` (glam), and for every f32
    /// `x`, `x.sqrt()` is finite and positive exactly when `x` is, so `len` passes its test
    /// exactly when `c.dot(c)` does; the barycentric denominator is tested as there.
    #[inline(always)]
    fn new(p: [Vec3; 3]) -> Option<Edges> {
        let e1 = p[1] - p[0];
        let e2 = p[2] - p[0];
        let c = e1.cross(e2);
        let len2 = c.dot(c);
        if !(len2.is_finite() && len2 > 0.0) {
            return None;
        }
        let (d00, d01, d11) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
        let den = d00 * d11 - d01 * d01;
        if !(den.is_finite() && den > 0.0) {
            return None;
        }
        Some(Edges {
            p0: p[0],
            e1,
            e2,
            c,
        })
    }
}

impl Geom {
    /// [`Geom::new`] of the vertices `e` was made of (which it accepts: see [`Edges::new`]),
    /// from `e`'s edges and cross product, by the same operations.
    #[inline(always)]
    fn from_edges(e: &Edges) -> Geom {
        let ng = e.c / e.c.length();
        Geom {
            p0: e.p0,
            e1: e.e1,
            e2: e.e2,
            ng,
            plane_d: ng.dot(e.p0),
        }
    }

    /// The plane and edges of triangle `p`, or `None` when it has no area (or no
    /// barycentric solve).
    #[inline]
    fn new(p: [Vec3; 3]) -> Option<Geom> {
        let e1 = p[1] - p[0];
        let e2 = p[2] - p[0];
        let c = e1.cross(e2);
        let len = c.length();
        if !(len.is_finite() && len > 0.0) {
            return None;
        }
        let ng = c / len;
        let (d00, d01, d11) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
        let den = d00 * d11 - d01 * d01;
        if !(den.is_finite() && den > 0.0) {
            return None;
        }
        Some(Geom {
            p0: p[0],
            e1,
            e2,
            ng,
            plane_d: ng.dot(p[0]),
        })
    }
}

/// The surface table, derived from the scene's meshes on demand instead of stored: surface
/// `i` is triangle `i − start[f]` of figure `f` (the last `f` with `start[f] ≤ i`). A
/// triangle with a NaN/infinite or missing vertex, or no area, has an index but no surface
/// ([`Surfs::get`] is `None`); it is never binned, so never drawn. Every derivation is the
/// same arithmetic, so a surface is the same bits each time it is asked for.
#[derive(Clone, Debug, Default)]
pub struct Surfs<'a> {
    figures: &'a [Figure],
    /// Per figure, the index of its first triangle; then the total.
    start: Vec<u32>,
}

impl<'a> Surfs<'a> {
    /// The table of `scene`'s triangles (at most `u32::MAX − 1`: `u32::MAX` means "no
    /// surface" to the rasteriser; the memory check refuses such a scene long before).
    pub fn new(scene: &'a Scene) -> Surfs<'a> {
        let mut start = Vec::with_capacity(scene.figures.len() + 1);
        let mut total = 0u64;
        start.push(0);
        for f in &scene.figures {
            total = (total + f.mesh.tris.len() as u64).min(u32::MAX as u64 - 1);
            start.push(total as u32);
        }
        Surfs {
            figures: &scene.figures,
            start,
        }
    }

    /// Indices in the table (surfaces and skipped triangles).
    pub fn len(&self) -> usize {
        self.start.last().map_or(0, |&n| n as usize)
    }

    /// Figure and triangle of index `i`.
    #[inline]
    fn locate(&self, i: u32) -> Option<(usize, usize)> {
        if i as usize >= self.len() {
            return None;
        }
        // start[0] = 0 ≤ i, so the point is ≥ 1.
        let f = self.start.partition_point(|&s| s <= i) - 1;
        Some((f, (i - self.start[f]) as usize))
    }

    /// The figure of surface `i` (0 for an index outside the table).
    #[inline]
    pub fn fig(&self, i: u32) -> u32 {
        self.locate(i).map_or(0, |(f, _)| f as u32)
    }

    /// The mesh triangle's vertices and its plane, or `None` for a skipped triangle.
    #[inline]
    fn corners(&self, i: u32) -> Option<(usize, [u32; 3], u32, Geom)> {
        let (f, t) = self.locate(i)?;
        let (v, face, g) = tri_geom(&self.figures.get(f)?.mesh, t)?;
        Some((f, v, face, g))
    }

    /// Calls `f(i, edges)` for every surface of the indices `range`, in increasing order (the
    /// figures walked in turn, without looking each index up): the surfaces
    /// [`Surfs::geom`] has, with its edges.
    #[inline]
    fn each_edges(&self, range: std::ops::Range<usize>, mut f: impl FnMut(u32, &Edges)) {
        for (fi, fig) in self.figures.iter().enumerate() {
            let (s0, s1) = (self.start[fi] as usize, self.start[fi + 1] as usize);
            let (a, b) = (range.start.max(s0), range.end.min(s1));
            for i in a..b {
                if let Some(e) = tri_edges(&fig.mesh, i - s0) {
                    f(i as u32, &e);
                }
            }
        }
    }

    /// Every surface with its index, in increasing order (skipped triangles left out, so
    /// the index is not the position in the iteration).
    pub fn iter(&self) -> impl Iterator<Item = (usize, Surf)> + '_ {
        (0..self.len()).filter_map(|i| Some((i, self.get(i)?)))
    }

    /// Surface `i`'s plane and edges (no normals), or `None` for a skipped triangle.
    #[inline]
    pub(crate) fn geom(&self, i: u32) -> Option<Geom> {
        self.corners(i).map(|(_, _, _, g)| g)
    }

    /// The finite vertices of triangle `i` for increasing indices (`None`: a vertex missing
    /// or NaN/infinite, or `i` outside the table): `fig` is the figure of the last one (0 at
    /// first), looked up again only when `i` is past it. [`Edges::new`] and [`Geom::new`] of
    /// them are [`tri_edges`]' and [`tri_geom`]'s.
    #[inline]
    fn corners_after(&self, fig: &mut usize, i: u32) -> Option<[Vec3; 3]> {
        let f = *fig;
        let (s0, s1) = (self.start.get(f).copied(), self.start.get(f + 1).copied());
        let (f, s0) = match (s0, s1) {
            (Some(s0), Some(s1)) if s0 <= i && i < s1 => (f, s0),
            _ => {
                let (f, _) = self.locate(i)?;
                *fig = f;
                (f, self.start[f])
            }
        };
        tri_corners(&self.figures.get(f)?.mesh, (i - s0) as usize)
    }

    /// The box of the vertices of the triangles `range` (`lo > hi` when none has a number):
    /// a NaN coordinate is ignored, and an infinite one makes the box infinite. It holds every
    /// vertex of every triangle [`tri_corners`] has.
    #[inline]
    fn vertex_box(&self, range: std::ops::Range<usize>) -> (Vec3, Vec3) {
        let (mut lo, mut hi) = (Vec3::INFINITY, Vec3::NEG_INFINITY);
        for (fi, fig) in self.figures.iter().enumerate() {
            let (s0, s1) = (self.start[fi] as usize, self.start[fi + 1] as usize);
            let (a, b) = (range.start.max(s0), range.end.min(s1));
            let m = &fig.mesh;
            let tris = m.tris.get(a.saturating_sub(s0)..b.saturating_sub(s0));
            for tri in tris.unwrap_or_default() {
                for k in tri.v {
                    if let Some(&v) = m.positions.get(k as usize) {
                        // `v.min(lo)` is `if v < lo { v } else { lo }` per component (glam):
                        // a NaN of `v` keeps `lo`, which is never NaN.
                        lo = v.min(lo);
                        hi = v.max(hi);
                    }
                }
            }
        }
        (lo, hi)
    }

    /// Surface `i` with its unit vertex normals, or `None` for a skipped triangle (or an
    /// index outside the table).
    #[inline]
    pub fn get(&self, i: usize) -> Option<Surf> {
        let i = u32::try_from(i).ok()?;
        let (f, v, face, g) = self.corners(i)?;
        let m = &self.figures.get(f)?.mesh;
        let nrm = |k: u32| m.normals.get(k as usize).copied().unwrap_or(Vec3::ZERO);
        let ng = g.ng;
        let unit = |v: Vec3| {
            if v.is_finite() {
                v.normalize_or(ng)
            } else {
                ng
            }
        };
        let normals = [unit(nrm(v[0])), unit(nrm(v[1])), unit(nrm(v[2]))];
        Some(Surf {
            fig: f as u32,
            face,
            p0: g.p0,
            e1: g.e1,
            e2: g.e2,
            ng,
            plane_d: g.plane_d,
            normals,
        })
    }
}

/// Triangle `t` of mesh `m`: its vertex indices, face and plane, or `None` when a vertex
/// is missing or NaN/infinite (skipped, never drawn) or it has no area.
#[inline(always)]
fn tri_geom(m: &soltex_scene::Mesh, t: usize) -> Option<([u32; 3], u32, Geom)> {
    let tri = m.tris.get(t)?;
    let get = |k: u32| m.positions.get(k as usize).copied();
    let (a, b, c) = (get(tri.v[0])?, get(tri.v[1])?, get(tri.v[2])?);
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return None;
    }
    Some((tri.v, tri.face, Geom::new([a, b, c])?))
}

/// [`tri_geom`]'s vertices' corner and edges, under the same conditions ([`Edges::new`]).
#[inline(always)]
fn tri_edges(m: &soltex_scene::Mesh, t: usize) -> Option<Edges> {
    let tri = m.tris.get(t)?;
    let get = |k: u32| m.positions.get(k as usize).copied();
    let (a, b, c) = (get(tri.v[0])?, get(tri.v[1])?, get(tri.v[2])?);
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return None;
    }
    Edges::new([a, b, c])
}

/// [`tri_edges`]' vertices, under the same conditions but the area.
#[inline(always)]
fn tri_corners(m: &soltex_scene::Mesh, t: usize) -> Option<[Vec3; 3]> {
    let tri = m.tris.get(t)?;
    let get = |k: u32| m.positions.get(k as usize).copied();
    let (a, b, c) = (get(tri.v[0])?, get(tri.v[1])?, get(tri.v[2])?);
    if !(a.is_finite() && b.is_finite() && c.is_finite()) {
        return None;
    }
    Some([a, b, c])
}

impl Surf {
    /// The barycentric solve's terms `(d00, d01, d11, 1/den)` (see [`Surf::bary_clamped_with`]).
    #[inline]
    pub fn bary_terms(&self) -> [f32; 4] {
        let (d00, d01, d11, inv_den) = bary_terms(self.e1, self.e2);
        [d00, d01, d11, inv_den]
    }

    /// Barycentric coordinates (b0, b1, b2) of a point of the plane, clamped into the triangle,
    /// from this surface's [`Surf::bary_terms`].
    #[inline]
    pub fn bary_clamped_with(&self, [d00, d01, d11, inv_den]: [f32; 4], p: Vec3) -> Vec3 {
        let q = p - self.p0;
        let (d20, d21) = (q.dot(self.e1), q.dot(self.e2));
        let b1 = (d11 * d20 - d01 * d21) * inv_den;
        let b2 = (d00 * d21 - d01 * d20) * inv_den;
        let b = Vec3::new(1.0 - b1 - b2, b1, b2);
        if b.min_element() >= 0.0 && b.is_finite() {
            return b;
        }
        let b = if b.is_finite() {
            b.max(Vec3::ZERO)
        } else {
            Vec3::splat(1.0)
        };
        let s = b.x + b.y + b.z;
        if s > 0.0 {
            b / s
        } else {
            Vec3::splat(1.0 / 3.0)
        }
    }

    #[inline]
    pub fn point(&self, b: Vec3) -> Vec3 {
        self.p0 + self.e1 * b.y + self.e2 * b.z
    }

    #[inline]
    pub fn centroid(&self) -> Vec3 {
        self.p0 + (self.e1 + self.e2) / 3.0
    }
}

/// The barycentric solve's terms of edges `e1`, `e2`: for q = P − p0,
/// (b1, b2) = inv · (q·e1, q·e2) with `(d00, d01, d11, 1/den)`. Computed where they are used
/// (the same arithmetic every time, so the same bits as if they were stored).
#[inline(always)]
fn bary_terms(e1: Vec3, e2: Vec3) -> (f32, f32, f32, f32) {
    let (d00, d01, d11) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let den = d00 * d11 - d01 * d01;
    (d00, d01, d11, 1.0 / den)
}

/// One projected triangle (a whole surface or a piece of a near-clipped one) of a band: its
/// surface, its three raster vertices and its surface's depth plane, 80 bytes. Only a band's
/// own pieces are held, while it is drawn ([`Setup::band_pieces`]). The edge equations and
/// the bounding box are derived from the vertices where they are used ([`ScreenTri::piece`]),
/// by the same arithmetic every time, so they are the same bits as if they were stored.
#[derive(Clone, Copy, Debug)]
pub struct ScreenTri {
    pub surf: u32,
    v: [DVec2; 3],
    /// The depth plane of the surface (see [`Piece`]).
    plane: [f64; 3],
}

/// A [`ScreenTri`] ready to sample: three edge equations `A·x + B·y + C ≥ 0` inside
/// (oriented so), its raster bounding box and its surface's depth plane. Perspective:
/// `1/depth = qa·x + qb·y + qc`; parallel: `depth = qa·x + qb·y + qc`.
#[derive(Clone, Copy, Debug)]
pub struct Piece {
    pub surf: u32,
    pub edges: [[f64; 3]; 3],
    pub xmin: f64,
    pub xmax: f64,
    pub ymin: f64,
    pub ymax: f64,
    pub plane: [f64; 3],
}

impl ScreenTri {
    /// The piece's raster x-range (its bounding box's columns).
    #[inline]
    pub fn x_range(&self) -> (f64, f64) {
        let v = &self.v;
        (
            v[0].x.min(v[1].x).min(v[2].x),
            v[0].x.max(v[1].x).max(v[2].x),
        )
    }

    /// The piece's raster bounding box `(xmin, xmax, ymin, ymax)`, the same bits as
    /// [`ScreenTri::piece`]'s.
    #[inline]
    pub fn bbox(&self) -> (f64, f64, f64, f64) {
        let v = &self.v;
        let (xmin, xmax) = self.x_range();
        (
            xmin,
            xmax,
            v[0].y.min(v[1].y).min(v[2].y),
            v[0].y.max(v[1].y).max(v[2].y),
        )
    }

    /// Edge equations and bounding box (`screen_tri` checked the vertices finite and the
    /// area non-zero when the piece was made).
    #[inline]
    pub fn piece(&self) -> Piece {
        let v = &self.v;
        let area = (v[1] - v[0]).perp_dot(v[2] - v[0]);
        let sign = area.signum();
        let mut edges = [[0.0; 3]; 3];
        for (i, e) in edges.iter_mut().enumerate() {
            let a = v[i];
            let b = v[(i + 1) % 3];
            // e(p) = (b − a) × (p − a), positive inside for a counter-clockwise (area > 0) order.
            let ea = -(b.y - a.y);
            let eb = b.x - a.x;
            let ec = -(ea * a.x + eb * a.y);
            *e = [ea * sign, eb * sign, ec * sign];
        }
        let (xmin, xmax, ymin, ymax) = self.bbox();
        Piece {
            surf: self.surf,
            edges,
            xmin,
            xmax,
            ymin,
            ymax,
            plane: self.plane,
        }
    }
}

/// Everything the bands need, built once: the bins. Surfaces are read from the scene's
/// meshes by index ([`Surfs`]) and depth planes derived per band, so the frame keeps no
/// per-triangle table but the bins' indices.
pub struct Setup<'a> {
    pub surfs: Surfs<'a>,
    /// Per band, in increasing order: the groups of [`GROUP`] consecutive surfaces (group `g`
    /// is the indices `g·GROUP .. (g+1)·GROUP`) of which some projected piece may cover a
    /// sample of the band, and maybe a few more (a group's box is a bound of its pieces), and
    /// single surfaces (`SINGLE | i`, those of groups of large triangles: see [`project`]). The
    /// pieces themselves are not kept: the band that draws them projects its groups'
    /// surfaces again ([`Setup::band_pieces`]), by the same arithmetic, and keeps the pieces
    /// that reach it.
    pub bins: Vec<Vec<u32>>,
    /// The rendered region (absolute pixels of the full frame).
    pub region: Region,
    /// Rows per band (the last band of the region may have fewer).
    pub band_rows: u32,
    /// The test that binned the pieces (region, viewport rows, band height).
    bounds: Bounds,
    /// Distinguishes this setup from every other one of the process (a worker's cached
    /// band pieces belong to one setup).
    pub id: u64,
}

impl Setup<'_> {
    /// Surface `i`, derived from the mesh (a zero surface for an index that has none: the
    /// bins list only surfaces).
    #[inline]
    pub fn surf(&self, i: u32) -> Surf {
        self.surfs.get(i as usize).unwrap_or_default()
    }

    /// The figure of surface `i`.
    #[inline]
    pub fn fig(&self, i: u32) -> u32 {
        self.surfs.fig(i)
    }

    /// The depth plane of surface `i` (see [`Piece`]); the plane `[0, 0, 0]` (behind the
    /// eye everywhere) for an index that has none.
    #[inline]
    pub fn depth_plane(&self, view: &View, i: u32) -> [f64; 3] {
        self.surfs
            .geom(i)
            .map_or([0.0; 3], |g| depth_plane(view, &g))
    }

    /// The surfaces binned in band `b` (a group's counted whole): the measure of its work
    /// by which the bands are claimed.
    pub fn band_surfaces(&self, b: usize) -> usize {
        let bin = self.bins.get(b).map_or(&[][..], Vec::as_slice);
        let total = self.surfs.len();
        bin.iter()
            .map(|&e| {
                if e & SINGLE != 0 && total <= SINGLE as usize {
                    1
                } else {
                    GROUP.min(total.saturating_sub(e as usize * GROUP))
                }
            })
            .sum()
    }

    /// The pixels of band `b`: all the region's columns, rows
    /// `[y0 + b·band_rows, min(y0 + (b+1)·band_rows, y1))`.
    pub fn band_rect(&self, b: usize) -> Region {
        let r = self.region;
        let y0 = (r.y0 as u64 + b as u64 * self.band_rows as u64).min(r.y1 as u64) as u32;
        let y1 = (y0 as u64 + self.band_rows as u64).min(r.y1 as u64) as u32;
        Region::new(r.x0, y0, r.x1, y1)
    }

    /// The projected pieces of band `b`, by surface, then by the fan of a near-clipped one:
    /// each surface of the band's groups is projected again, and its pieces that reach the
    /// band are kept, by the binning's test of a piece ([`Bounds::bands`]), each with its
    /// surface's depth plane. The same pieces whatever the groups: a group is listed in every
    /// band one of its pieces reaches ([`project`]), so a listed group's surface that reaches
    /// no piece here adds nothing.
    pub fn band_pieces(&self, view: &View, b: usize, out: &mut Vec<ScreenTri>) {
        out.clear();
        let mut clipped = Vec::with_capacity(4);
        let Some(bin) = self.bins.get(b) else {
            return;
        };
        out.reserve(bin.len() * GROUP);
        let (mut fig, total) = (0, self.surfs.len());
        for &entry in bin {
            let surfaces = if entry & SINGLE != 0 && total <= SINGLE as usize {
                let si = (entry & !SINGLE) as usize;
                si..si + 1
            } else {
                let g = entry as usize * GROUP;
                g..(g + GROUP).min(total)
            };
            for si in surfaces {
                let si = si as u32;
                let Some(p) = self.surfs.corners_after(&mut fig, si) else {
                    continue;
                };
                let Some(e) = Edges::new(p) else {
                    continue;
                };
                let first = out.len();
                pieces(view, &e, si, &mut clipped, |st, (bbox, _)| {
                    if self
                        .bounds
                        .bands(bbox)
                        .is_some_and(|(b0, b1)| b0 <= b && b <= b1)
                    {
                        out.push(st);
                    }
                });
                if out.len() > first {
                    // `Geom::new` accepts exactly what `Edges::new` does (tested), with the
                    // same edges: the plane of the pieces' surface.
                    let plane = depth_plane(view, &Geom::from_edges(&e));
                    out[first..].iter_mut().for_each(|st| st.plane = plane);
                }
            }
        }
    }
}

/// The band test of the binning: the region's rows and columns, the viewport's rows.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    ry0: f64,
    rx0: f64,
    rx1: f64,
    top: f64,
    bottom: f64,
    rows: f64,
    /// `1/rows` when `rows` is a power of two (16 by default): then `1/rows` is exact, so
    /// `x · (1/rows)` and `x / rows` round the same real number once and are the same f64
    /// for every x; `None`: divide.
    inv_rows: Option<f64>,
    nbands: usize,
}

impl Bounds {
    fn new(view: &View, region: Region, band_rows: u32) -> Bounds {
        let (ry0, ry1) = (region.y0 as f64, region.y1 as f64);
        Bounds {
            ry0,
            rx0: region.x0 as f64,
            rx1: region.x1 as f64,
            top: ry0.max(view.vp_y0 as f64),
            bottom: ry1.min(view.vp_y1 as f64),
            rows: band_rows as f64,
            inv_rows: band_rows.is_power_of_two().then(|| 1.0 / band_rows as f64),
            nbands: region.height().div_ceil(band_rows) as usize,
        }
    }

    /// The first and last band a piece reaches, if any.
    ///
    /// A sample (sx, sy) of row py is covered only if xmin ≤ sx ≤ xmax and ymin ≤ sy ≤ ymax,
    /// with py ≤ sy < py + 1: a piece reaches band b iff its y-range meets the band's rows
    /// [top, bottom] (as reals) and its x-range the region's columns.
    #[inline]
    fn bands(&self, (xmin, xmax, ymin, ymax): (f64, f64, f64, f64)) -> Option<(usize, usize)> {
        if xmax < self.rx0 || xmin > self.rx1 || self.nbands == 0 {
            return None;
        }
        let (lo, hi) = (ymin.max(self.top), ymax.min(self.bottom));
        if !(lo <= hi) {
            return None;
        }
        // `x as usize` is `x.floor().max(0.0) as usize` for every x (it truncates toward
        // zero and saturates, NaN and negatives to 0), without the library call `floor` is
        // on the baseline x86-64 target.
        let band = |y: f64| match self.inv_rows {
            Some(inv) => ((y - self.ry0) * inv) as usize,
            None => ((y - self.ry0) / self.rows) as usize,
        };
        Some((band(lo), band(hi).min(self.nbands - 1)))
    }
}

/// Rows per band by default.
pub const BAND_ROWS: u32 = 16;

/// Columns per tile: a band is rasterised and shaded in tiles of at most this many columns,
/// so a worker's depth samples and fragment lists stay the same size (and in cache) however
/// wide the image is. The result does not depend on it (a pixel is a function of its
/// absolute coordinates).
pub const TILE_COLS: u32 = 256;

/// The tiles of a band's rectangle, left to right: all its rows, [`TILE_COLS`] columns each
/// (the last one narrower).
pub fn tiles(rect: Region) -> impl Iterator<Item = Region> {
    (rect.x0..rect.x1)
        .step_by(TILE_COLS as usize)
        .map(move |x| Region::new(x, rect.y0, (x + TILE_COLS).min(rect.x1), rect.y1))
}

/// Depth at raster point (x, y) on a surface's plane.
#[inline]
pub fn depth_at(view: &View, plane: &[f64; 3], x: f64, y: f64) -> f64 {
    let v = plane[0] * x + plane[1] * y + plane[2];
    if view.perspective { 1.0 / v } else { v }
}

/// Clips a camera-space polygon against `z ≥ near` (Sutherland–Hodgman, one plane).
fn clip_near(poly: &[Vec3], near: f32, out: &mut Vec<Vec3>) {
    out.clear();
    for i in 0..poly.len() {
        let a = poly[i];
        let b = poly[(i + 1) % poly.len()];
        let (ina, inb) = (a.z >= near, b.z >= near);
        if ina {
            out.push(a);
        }
        if ina != inb {
            let t = (near - a.z) / (b.z - a.z);
            let mut p = a + (b - a) * t;
            p.z = near;
            out.push(p);
        }
    }
}

/// Projects and clips every triangle of the scene (in parallel over contiguous chunks of the
/// surface table, merged in order so the result does not depend on `threads`), and bins the
/// surfaces whose pieces reach `region` into its bands of `band_rows` rows (at least 1).
pub fn build<'a>(
    scene: &'a Scene,
    view: &View,
    region: Region,
    band_rows: u32,
    threads: usize,
) -> Setup<'a> {
    static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
    let surfs = Surfs::new(scene);
    let band_rows = band_rows.max(1);
    let bounds = Bounds::new(view, region, band_rows);
    let nbands = bounds.nbands;
    let total = surfs.len();
    // Whole groups per chunk, so that a group's box is made by one chunk.
    let chunk = total
        .div_ceil(threads.max(1))
        .max(1024)
        .next_multiple_of(GROUP);
    let parts: Vec<Vec<Vec<u32>>> = if total <= chunk {
        vec![project(view, &bounds, &surfs, 0..total)]
    } else {
        let nchunks = total.div_ceil(chunk);
        soltex_scene::pool::map(nchunks, nchunks, |c| {
            project(
                view,
                &bounds,
                &surfs,
                c * chunk..((c + 1) * chunk).min(total),
            )
        })
    };
    // The first part's bins become the merged ones, each grown once to its final length,
    // and the others are appended, each dropped once copied: with one part (one thread or a
    // small scene) nothing is copied.
    let mut parts = parts.into_iter();
    let mut bins = parts.next().unwrap_or_default();
    bins.resize(nbands, Vec::new());
    let rest: Vec<Vec<Vec<u32>>> = parts.collect();
    for (b, bin) in bins.iter_mut().enumerate() {
        let more: usize = rest.iter().map(|p| p.get(b).map_or(0, Vec::len)).sum();
        bin.reserve_exact(more);
    }
    for part in rest {
        for (bin, more) in bins.iter_mut().zip(part) {
            bin.extend(more);
        }
    }
    Setup {
        surfs,
        bins,
        region,
        band_rows,
        bounds,
        id: NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
    }
}

/// Surfaces per group of the bins (a power of two). A mesh's consecutive triangles are
/// neighbours, mostly (a generated sphere's 16 are a 128th of a row around it): the
/// group's box rarely reaches more bands than its triangles do.
pub(crate) const GROUP: usize = 16;

/// A group whose box reaches more bands than this is binned surface by surface instead (a
/// bin entry `SINGLE | i` is surface `i` alone, in the bands its own pieces reach): large
/// triangles, each of many bands, would otherwise be projected again in every band of the
/// group's.
const GROUP_BANDS: usize = 2;
const SINGLE: u32 = 1 << 31;

/// The bins (per band, the groups and single surfaces in increasing order of their indices)
/// of the surfaces `range` (whole groups: `range.start` is a multiple of [`GROUP`]). A group
/// is binned by the box of its triangles' vertices ([`box_bands`]): every band one of its
/// pieces reaches, and a few more perhaps. A group whose box reaches more than
/// [`GROUP_BANDS`] bands, or cannot be bounded so (it reaches the near plane, or holds huge
/// numbers), is binned surface by surface, each in the bands its pieces reach, as the binning
/// tests a piece.
fn project(
    view: &View,
    bounds: &Bounds,
    surfs: &Surfs<'_>,
    range: std::ops::Range<usize>,
) -> Vec<Vec<u32>> {
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bounds.nbands];
    let mut clipped = Vec::with_capacity(4);
    debug_assert!(range.start.is_multiple_of(GROUP));
    // Single surfaces are told from groups by the top bit: only while no index has it.
    let singles = surfs.len() <= SINGLE as usize;
    for g0 in range.clone().step_by(GROUP) {
        let group = g0..(g0 + GROUP).min(range.end);
        let (lo, hi) = surfs.vertex_box(group.clone());
        if !(lo.x <= hi.x && lo.y <= hi.y && lo.z <= hi.z) {
            continue; // No vertex with a number.
        }
        let reach = box_bands(view, bounds, lo, hi);
        let tight = reach.is_some_and(|r| r.is_none_or(|(b0, b1)| b1 - b0 < GROUP_BANDS));
        if tight || !singles {
            let reach = reach.unwrap_or_else(|| {
                let mut reach: Option<(usize, usize)> = None;
                surfs.each_edges(group.clone(), |si, e| {
                    pieces(view, e, si, &mut clipped, |_, (bbox, _)| {
                        if let Some((b0, b1)) = bounds.bands(bbox) {
                            reach =
                                Some(reach.map_or((b0, b1), |(a0, a1)| (a0.min(b0), a1.max(b1))));
                        }
                    });
                });
                reach
            });
            if let Some((b0, b1)) = reach {
                for bin in bins.get_mut(b0..=b1).unwrap_or_default() {
                    bin.push((g0 / GROUP) as u32);
                }
            }
            continue;
        }
        // Each surface of the group in the bands its own pieces reach.
        surfs.each_edges(group.clone(), |si, e| {
            let mut reach: Option<(usize, usize)> = None;
            pieces(view, e, si, &mut clipped, |_, (bbox, _)| {
                if let Some((b0, b1)) = bounds.bands(bbox) {
                    reach = Some(reach.map_or((b0, b1), |(a0, a1)| (a0.min(b0), a1.max(b1))));
                }
            });
            if let Some((b0, b1)) = reach {
                for bin in bins.get_mut(b0..=b1).unwrap_or_default() {
                    bin.push(si | SINGLE);
                }
            }
        });
    }
    // Exact capacities: the bins are what the frame keeps of its triangles.
    bins.iter_mut().for_each(Vec::shrink_to_fit);
    bins
}

/// The bands the pieces of triangles with vertices in the box `lo..=hi` may reach: a band
/// range that holds every band [`Bounds::bands`] gives one of their pieces (`Some(None)`:
/// none), or `None` when the box cannot tell (it reaches the near plane, or its numbers are
/// not finite).
///
/// Why it holds: [`pieces`] projects a vertex `q` (`p0 + (p1 − p0)` in f32, within a few ulps
/// of the mesh vertex) by `View::camera_from_world` in f32, whose result differs from the exact
/// `axis · (v − eye)` of the mesh vertex `v` by less than `err` (below: 2⁻²⁴ per rounding,
/// a dozen roundings at most, each of a term at most `(|v| + |eye|)·|axis|₁`, taken 8× over).
/// The exact camera coordinates of the box's points lie in the box `clo..chi` of its corners'
/// (a linear map, bounded per axis by the corners' coordinates), so each computed one lies in
/// that box widened by `err`. Its z being at least the near plane, each triangle is one piece
/// (not clipped), whose raster coordinates `(ax·x + bx·z)/z`, `(−ay·y + by·z)/z` (f64, of the
/// f32 camera coordinates: rounding relative 2⁻⁵² of the terms) lie within the extremes of
/// `x/z` and `y/z` over the widened box (at its corners, z > 0), widened by the terms'
/// magnitude times 10⁻⁷. The piece's bounding box lies in that, and a larger bounding box
/// gives a larger band range ([`Bounds::bands`] is monotone in each bound), so the range
/// holds the piece's.
fn box_bands(view: &View, bounds: &Bounds, lo: Vec3, hi: Vec3) -> Option<Option<(usize, usize)>> {
    let (lo, hi, eye) = (lo.as_dvec3(), hi.as_dvec3(), view.eye.as_dvec3());
    let size = lo.abs().max(hi.abs()).max_element() + eye.abs().max_element() + 1.0;
    let mut clo = [0.0f64; 3];
    let mut chi = [0.0f64; 3];
    for (k, axis) in [view.right, view.up, view.forward].iter().enumerate() {
        let a = axis.as_dvec3();
        let (mut l, mut h) = (0.0, 0.0);
        for c in 0..3 {
            let (u, v) = (a[c] * (lo[c] - eye[c]), a[c] * (hi[c] - eye[c]));
            l += u.min(v);
            h += u.max(v);
        }
        let err = 8.0 * 12.0 * f32::EPSILON as f64 * size * (a.abs().element_sum() + 1.0);
        clo[k] = l - err;
        chi[k] = h + err;
    }
    if !(clo.iter().chain(&chi).all(|c| c.is_finite()) && clo[2] >= view.near as f64) {
        return None;
    }
    // The range of `scale · x/z + offset` over the box's x and z (z > 0), or of
    // `scale · x + offset` in parallel projection, widened for the f64 rounding.
    let range = |k: usize, scale: f64, offset: f64| {
        let (r0, r1) = if view.perspective {
            let (z0, z1) = (clo[2], chi[2]);
            (
                (clo[k] / z0).min(clo[k] / z1),
                (chi[k] / z0).max(chi[k] / z1),
            )
        } else {
            (clo[k], chi[k])
        };
        let (a, b) = (scale * r0 + offset, scale * r1 + offset);
        let slack = 1e-7 * (scale.abs() * r0.abs().max(r1.abs()) + offset.abs() + 1.0);
        (a.min(b) - slack, a.max(b) + slack)
    };
    let (xmin, xmax) = range(0, view.ax, view.bx);
    let (ymin, ymax) = range(1, -view.ay, view.by);
    if !(xmin.is_finite() && xmax.is_finite() && ymin.is_finite() && ymax.is_finite()) {
        return None;
    }
    Some(bounds.bands((xmin, xmax, ymin, ymax)))
}

/// Calls `f(piece, (bbox, single))` for each projected piece of surface `s` (index `si`)
/// that lies on the viewport (without its depth plane): the whole triangle, or the fan of
/// its near-clipped polygon (`single`: the surface was not clipped, so it has this one
/// piece).
#[inline(always)]
fn pieces(
    view: &View,
    s: &Edges,
    si: u32,
    clipped: &mut Vec<Vec3>,
    mut f: impl FnMut(ScreenTri, ((f64, f64, f64, f64), bool)),
) {
    let cam = [
        view.camera_from_world(s.p0),
        view.camera_from_world(s.p0 + s.e1),
        view.camera_from_world(s.p0 + s.e2),
    ];
    let near = view.near;
    if cam[0].z >= near && cam[1].z >= near && cam[2].z >= near {
        // The common case: the whole triangle, one piece.
        let r = [
            view.raster_from_camera(cam[0]),
            view.raster_from_camera(cam[1]),
            view.raster_from_camera(cam[2]),
        ];
        if let Some(p) = on_viewport(view, si, r) {
            f(p.0, (p.1, true));
        }
        return;
    }
    if cam[0].z < near && cam[1].z < near && cam[2].z < near {
        return; // Wholly behind the near plane.
    }
    clip_near(&cam, view.near, clipped);
    let poly: &[Vec3] = clipped;
    if poly.len() < 3 {
        return;
    }
    let mut r = [DVec2::ZERO; 4];
    for (o, c) in r.iter_mut().zip(poly) {
        *o = view.raster_from_camera(*c);
    }
    // Fan the (convex) clipped polygon into triangles sharing r[0].
    for k in 1..poly.len() - 1 {
        if let Some(p) = on_viewport(view, si, [r[0], r[k], r[k + 1]]) {
            f(p.0, (p.1, false));
        }
    }
}

/// The piece of raster vertices `v` and its bounding box, if it has an area and meets the
/// viewport.
#[inline(always)]
fn on_viewport(view: &View, si: u32, v: [DVec2; 3]) -> Option<(ScreenTri, (f64, f64, f64, f64))> {
    let st = screen_tri(si, v)?;
    let bbox = st.bbox();
    let (xmin, xmax, ymin, ymax) = bbox;
    let (vx0, vx1) = (view.vp_x0 as f64, view.vp_x1 as f64);
    let (vy0, vy1) = (view.vp_y0 as f64, view.vp_y1 as f64);
    if xmax < vx0 || xmin > vx1 || ymax < vy0 || ymin > vy1 {
        return None; // Off the viewport.
    }
    Some((st, bbox))
}

/// The plane of 1/depth (perspective) or depth (parallel) over raster space.
fn depth_plane(view: &View, s: &Geom) -> [f64; 3] {
    let n = s.ng.as_dvec3();
    let d = s.plane_d as f64;
    let (f, r, u) = (
        view.forward.as_dvec3(),
        view.right.as_dvec3(),
        view.up.as_dvec3(),
    );
    let eye = view.eye.as_dvec3();
    if view.perspective {
        // dir(x, y) = f + r·(x − bx)/ax + u·(by − y)/ay; depth = (d − n·eye)/(n·dir).
        let k = d - n.dot(eye);
        let (nr, nu, nf) = (n.dot(r) / view.ax, n.dot(u) / view.ay, n.dot(f));
        let a = nr / k;
        let b = -nu / k;
        let c = (nf - nr * view.bx + nu * view.by) / k;
        [a, b, c]
    } else {
        // origin(x, y) = eye + r·(x − bx)/ax + u·(by − y)/ay; depth = (d − n·origin)/(n·f).
        let nf = n.dot(f);
        let (nr, nu) = (n.dot(r) / view.ax, n.dot(u) / view.ay);
        let a = -nr / nf;
        let b = nu / nf;
        let c = (d - n.dot(eye) + nr * view.bx - nu * view.by) / nf;
        [a, b, c]
    }
}

#[inline(always)]
fn screen_tri(surf: u32, v: [DVec2; 3]) -> Option<ScreenTri> {
    if !(v[0].is_finite() && v[1].is_finite() && v[2].is_finite()) {
        return None;
    }
    let area = (v[1] - v[0]).perp_dot(v[2] - v[0]);
    if area == 0.0 || !area.is_finite() {
        return None;
    }
    Some(ScreenTri {
        surf,
        v,
        plane: [0.0; 3],
    })
}

/// Top-left style tie rule: a sample exactly on an edge belongs to the triangle on one side
/// only, so shared edges are neither doubled nor dropped.
#[inline]
pub fn inside(e: &[f64; 3], x: f64, y: f64) -> bool {
    let v = e[0] * x + e[1] * y + e[2];
    v > 0.0 || (v == 0.0 && (e[0] > 0.0 || (e[0] == 0.0 && e[1] > 0.0)))
}

#[cfg(test)]
mod tests;
