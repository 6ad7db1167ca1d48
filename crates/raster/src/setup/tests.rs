//! Tests of the surface table, the binning by groups and the bands' pieces.

use super::*;
use crate::tests::{figure, scene_with};
use soltex_mesh::{Mesh, Tri, r#gen};

/// A figure of four triangles: good, a NaN vertex, no area, a vertex index out of range.
fn awkward() -> Mesh {
    let p = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    Mesh {
        positions: vec![
            p(0.0, 0.0, 0.0),
            p(10.0, 0.0, 0.0),
            p(0.0, 10.0, 0.0),
            p(f32::NAN, 0.0, 0.0),
            p(20.0, 0.0, 0.0),
        ],
        normals: vec![Vec3::Z, Vec3::new(0.0, 0.0, 2.0), Vec3::NAN],
        tris: vec![
            Tri {
                v: [0, 1, 2],
                face: 1,
            },
            Tri {
                v: [0, 3, 2],
                face: 1,
            },
            Tri {
                v: [0, 1, 4],
                face: 1,
            },
            Tri {
                v: [0, 1, 9],
                face: 1,
            },
        ],
        face_count: 1,
    }
}

#[test]
fn the_table_derives_surfaces_by_index() {
    let cube = r#gen::cube(10.0).unwrap();
    let n = cube.tris.len();
    let figs = vec![
        figure(cube.clone(), Vec3::ONE),
        figure(Mesh::default(), Vec3::ONE),
        figure(awkward(), Vec3::ONE),
    ];
    let scene = scene_with(figs, 16, 16, 1);
    let surfs = Surfs::new(&scene);
    assert_eq!(surfs.len(), n + 4);
    // Figures by index, across the empty one; outside the table, nothing.
    assert_eq!((surfs.fig(0), surfs.fig(n as u32 - 1)), (0, 0));
    assert_eq!((surfs.fig(n as u32), surfs.fig(n as u32 + 3)), (2, 2));
    assert!(surfs.get(n + 4).is_none() && surfs.geom(u32::MAX).is_none());
    // The skipped triangles have an index and no surface.
    let valid: Vec<usize> = surfs.iter().map(|(i, _)| i).collect();
    assert_eq!(valid, (0..=n).collect::<Vec<_>>());
    // A surface is its triangle's plane and edges, with unit normals (the NaN one and a
    // missing one replaced by the geometric normal).
    let s = surfs.get(n).unwrap();
    assert_eq!((s.fig, s.face), (2, 1));
    assert_eq!(
        (s.p0, s.e1, s.e2),
        (Vec3::ZERO, Vec3::X * 10.0, Vec3::Y * 10.0)
    );
    assert_eq!((s.ng, s.plane_d), (Vec3::Z, 0.0));
    assert_eq!(s.normals, [Vec3::Z, Vec3::Z, Vec3::Z]);
    let t = surfs.get(3).unwrap();
    let tri = cube.tris[3];
    let p = |k: usize| cube.positions[tri.v[k] as usize];
    assert_eq!((t.p0, t.e1, t.e2), (p(0), p(1) - p(0), p(2) - p(0)));
    // The walk over increasing indices agrees with the lookup of each one.
    let mut fig = 0;
    for i in (0..surfs.len() as u32).step_by(3).chain([n as u32 + 1]) {
        let a = surfs.corners_after(&mut fig, i).and_then(Geom::new);
        assert_eq!(
            a.map(|g| (g.p0, g.e1, g.e2)),
            surfs.geom(i).map(|g| (g.p0, g.e1, g.e2)),
            "{i}"
        );
    }
}

#[test]
fn the_binning_edges_and_band_numbers_are_the_planes_and_divisions() {
    // Edges::new accepts exactly the triangles Geom::new does, with the same edges.
    let mut bits = crate::tests::xorshift(7);
    let mut unit = move || (bits() >> 11) as f64 / (1u64 << 53) as f64;
    let specials = [
        0.0,
        -0.0,
        1e-30,
        1e-20,
        3e19,
        1e30,
        f32::MAX,
        f32::MIN_POSITIVE,
    ];
    let mut tried = (0, 0);
    for k in 0..20_000 {
        let mut c = || {
            if k % 3 == 0 {
                let sign = if unit() < 0.5 { -1.0 } else { 1.0 };
                specials[(unit() * 8.0) as usize % 8] * sign
            } else {
                ((unit() - 0.5) * 10f64.powi((unit() * 40.0) as i32 - 20)) as f32
            }
        };
        let p0 = Vec3::new(c(), c(), c());
        let (p1, p2) = if k % 5 == 0 {
            (p0 + Vec3::new(c(), 0.0, 0.0), p0 + Vec3::new(c(), 0.0, 0.0))
        } else {
            (Vec3::new(c(), c(), c()), Vec3::new(c(), c(), c()))
        };
        let (g, e) = (Geom::new([p0, p1, p2]), Edges::new([p0, p1, p2]));
        assert_eq!(
            g.map(|g| (g.p0, g.e1, g.e2)),
            e.map(|e| (e.p0, e.e1, e.e2)),
            "{p0} {p1} {p2}"
        );
        if g.is_some() {
            tried.0 += 1
        } else {
            tried.1 += 1
        }
    }
    assert!(tried.0 > 1000 && tried.1 > 1000, "{tried:?}");
    // Band numbers by the reciprocal are the quotients.
    let view = View::new(
        &crate::tests::scene_with(Vec::new(), 64, 48, 1).camera,
        64,
        48,
    )
    .unwrap();
    for rows in [1, 2, 7, 16, 64] {
        let b = Bounds::new(&view, Region::new(0, 3, 64, 48), rows);
        assert_eq!(b.inv_rows.is_some(), rows != 7);
        let by_division = Bounds {
            inv_rows: None,
            ..b
        };
        for _ in 0..20_000 {
            // Near band edges too: whole rows plus or minus an ulp or so.
            let y = if unit() < 0.3 {
                (unit() * 60.0).floor() + (unit() - 0.5) * 1e-13
            } else {
                (unit() - 0.3) * 60.0
            };
            let x = unit() * 64.0;
            let bbox = (x, x + 1.0, y, y + unit() * 20.0);
            assert_eq!(b.bands(bbox), by_division.bands(bbox), "{rows} {bbox:?}");
        }
    }
}

#[test]
fn bins_list_surfaces_and_bands_carry_their_planes() {
    let figs = vec![
        figure(r#gen::sphere(60.0, 16, 8).unwrap(), Vec3::ONE),
        figure(awkward(), Vec3::ONE),
    ];
    let scene = scene_with(figs, 64, 48, 1);
    let view = View::new(&scene.camera, 64, 48).unwrap();
    let setup = build(&scene, &view, Region::full(64, 48), 8, 2);
    let mut pieces = Vec::new();
    let mut seen = 0;
    for b in 0..setup.bins.len() {
        assert!(setup.bins[b].windows(2).all(|w| first(w[0]) < first(w[1])));
        setup.band_pieces(&view, b, &mut pieces);
        for st in &pieces {
            assert!(setup.surfs.get(st.surf as usize).is_some());
            assert_eq!(st.piece().plane, setup.depth_plane(&view, st.surf));
            seen += 1;
        }
    }
    assert!(seen > 0);
}

/// The first surface index of a bin entry.
fn first(entry: u32) -> u32 {
    if entry & SINGLE != 0 {
        entry & !SINGLE
    } else {
        entry * GROUP as u32
    }
}

/// What a band drew before the bins held groups: every surface's pieces that reach the band
/// by the binning's test of a piece, in surface order, each with its surface's depth plane
/// (the bins listed a surface in exactly the bands its pieces reach).
fn every_surface_pieces(setup: &Setup<'_>, view: &View, b: usize) -> Vec<ScreenTri> {
    let (mut out, mut clipped) = (Vec::new(), Vec::new());
    for si in 0..setup.surfs.len() as u32 {
        let Some(g) = setup.surfs.geom(si) else {
            continue;
        };
        let e = Edges {
            p0: g.p0,
            e1: g.e1,
            e2: g.e2,
            c: g.e1.cross(g.e2),
        };
        pieces(view, &e, si, &mut clipped, |st, (bbox, _)| {
            if setup
                .bounds
                .bands(bbox)
                .is_some_and(|(b0, b1)| b0 <= b && b <= b1)
            {
                out.push(ScreenTri {
                    plane: depth_plane(view, &g),
                    ..st
                });
            }
        });
    }
    out
}

/// The bits of a band's pieces.
fn piece_bits(p: &[ScreenTri]) -> Vec<(u32, [u64; 6], [u64; 3])> {
    p.iter()
        .map(|t| {
            let v = [t.v[0].x, t.v[0].y, t.v[1].x, t.v[1].y, t.v[2].x, t.v[2].y];
            (t.surf, v.map(f64::to_bits), t.plane.map(f64::to_bits))
        })
        .collect()
}

/// A soup of `n` triangles, vertices with coordinates of every magnitude from 10⁻⁶ to 10⁷
/// around `centre` (most small enough to be seen, some huge, some across the near plane,
/// some with a NaN).
fn soup(n: usize, centre: Vec3, seed: u64) -> Mesh {
    let mut bits = crate::tests::xorshift(seed);
    let mut unit = move || (bits() >> 11) as f32 / (1u64 << 53) as f32;
    let mut positions = Vec::new();
    for k in 0..n {
        let scale = 10f32
            .powf(unit() * 13.0 - 6.0)
            .min(if k % 4 == 0 { 1e7 } else { 30.0 });
        let c = centre + Vec3::new(unit() - 0.5, unit() - 0.5, unit() - 0.5) * 60.0;
        for j in 0..3 {
            let d = Vec3::new(unit() - 0.5, unit() - 0.5, unit() - 0.5) * scale;
            // Now and then a vertex with a NaN coordinate: its triangle is skipped.
            let nan = if (k + j) % 11 == 0 { f32::NAN } else { 0.0 };
            positions.push(c + d + Vec3::new(0.0, nan, 0.0));
        }
    }
    let tris = (0..n as u32)
        .map(|t| Tri {
            v: [3 * t, 3 * t + 1, 3 * t + 2],
            face: 0,
        })
        .collect();
    Mesh {
        positions,
        normals: Vec::new(),
        tris,
        face_count: 1,
    }
}

#[test]
fn group_bins_give_every_band_the_pieces_of_surface_bins() {
    let sphere = || figure(r#gen::sphere(60.0, 64, 32).unwrap(), Vec3::ONE);
    let mut scenes = Vec::new();
    // Perspective, the sphere in front; with a triangle soup; from inside the sphere (the
    // near plane clips the groups around the eye); parallel.
    scenes.push(scene_with(
        vec![sphere(), figure(awkward(), Vec3::ONE)],
        97,
        61,
        1,
    ));
    let mut s = scene_with(
        vec![
            figure(soup(3000, Vec3::ZERO, 11), Vec3::ONE),
            sphere(),
            figure(soup(500, Vec3::new(0.0, 0.0, -90.0), 5), Vec3::ONE),
        ],
        80,
        64,
        1,
    );
    scenes.push(s.clone());
    s.camera.eye = Vec3::new(3.0, 5.0, -20.0);
    scenes.push(s.clone());
    s.camera = crate::tests::pixel_camera(80, 64);
    s.camera.eye = Vec3::new(10.0, 30.0, -100.0);
    scenes.push(s);
    let (mut seen, mut clipped, mut singles, mut groups) = (0, 0, 0, 0);
    for scene in &scenes {
        let (w, h) = (scene.settings.width, scene.settings.height);
        let view = View::new(&scene.camera, w, h).unwrap();
        for (region, rows, threads) in [
            (Region::full(w, h), 16, 1),
            (Region::full(w, h), 7, 2),
            (Region::new(13, 9, w - 20, h - 3), 1, 3),
        ] {
            let setup = build(scene, &view, region, rows, threads);
            let mut got = Vec::new();
            for b in 0..setup.bins.len() {
                assert!(setup.bins[b].windows(2).all(|w| first(w[0]) < first(w[1])));
                singles += setup.bins[b].iter().filter(|&&e| e & SINGLE != 0).count();
                groups += setup.bins[b].iter().filter(|&&e| e & SINGLE == 0).count();
                setup.band_pieces(&view, b, &mut got);
                let want = every_surface_pieces(&setup, &view, b);
                let (got_bits, want_bits) = (piece_bits(&got), piece_bits(&want));
                let first = got_bits.iter().zip(&want_bits).position(|(g, w)| g != w);
                assert!(
                    got_bits == want_bits,
                    "band {b} of {region}: {} pieces for {}, first difference {:?}",
                    got.len(),
                    want.len(),
                    first.map(|k| (&got_bits[k], &want_bits[k]))
                );
                seen += got.len();
                clipped += got.windows(2).filter(|p| p[0].surf == p[1].surf).count();
            }
        }
    }
    assert!(
        seen > 10_000 && clipped > 10,
        "{seen} pieces, {clipped} fans"
    );
    assert!(
        singles > 100 && groups > 100,
        "{singles} single surfaces, {groups} groups"
    );
}
