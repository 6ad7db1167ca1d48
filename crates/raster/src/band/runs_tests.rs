//! Tests of `band::runs` against the span path it replaces: the same depth grids and the same
//! layer-pass samples on random pieces (slivers, near-horizontal and near-vertical edges,
//! shared edges, vertices on and next to sample centres, n = 1..8, tiles that clip), and each
//! run the brute-force set of samples that pass every edge test.

use super::runs::Run;
use super::*;
use glam::DVec2;

/// The piece of the raster triangle `v`, by `ScreenTri::piece`'s arithmetic (`None` when
/// `screen_tri` would drop it: zero or non-finite area).
fn piece(surf: u32, v: [DVec2; 3], plane: [f64; 3]) -> Option<Piece> {
    let area = (v[1] - v[0]).perp_dot(v[2] - v[0]);
    if area == 0.0 || !area.is_finite() {
        return None;
    }
    let sign = area.signum();
    let mut edges = [[0.0; 3]; 3];
    for (i, e) in edges.iter_mut().enumerate() {
        let (a, b) = (v[i], v[(i + 1) % 3]);
        let ea = -(b.y - a.y);
        let eb = b.x - a.x;
        let ec = -(ea * a.x + eb * a.y);
        *e = [ea * sign, eb * sign, ec * sign];
    }
    Some(Piece {
        surf,
        edges,
        xmin: v[0].x.min(v[1].x).min(v[2].x),
        xmax: v[0].x.max(v[1].x).max(v[2].x),
        ymin: v[0].y.min(v[1].y).min(v[2].y),
        ymax: v[0].y.max(v[1].y).max(v[2].y),
        plane,
    })
}

/// The depth pass of `depth_piece` as the AVX2 copy of `rasterise_tile` compiles it.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn depth_piece_avx2(
    st: &Piece,
    persp: bool,
    grid: (Region, u32, i64, usize),
    clip: ((u32, u32), (u32, u32)),
    zd: &mut [f32],
    zs: &mut [u32],
) {
    depth_piece::<true>(st, persp, grid, clip, true, zd, zs)
}

/// The runs of `Runs::<true>` (the AVX2 copy's edge tests), as `rasterise_tile_avx2`
/// compiles them.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn runs_avx2(st: &Piece, n: u32, clip: ((u32, u32), (u32, u32))) -> Option<Vec<Run>> {
    Runs::<true>::clipped(st, n, clip.0, clip.1).map(|r| r.collect())
}

/// Random raster triangles of the kinds that stress a coverage rule, near the tile
/// `0..W × 0..H`: the vertices are drawn per case from one of several distributions.
struct Gen<F: FnMut() -> u64> {
    next: F,
}

const W: u32 = 14;
const H: u32 = 11;

impl<F: FnMut() -> u64> Gen<F> {
    fn unit(&mut self) -> f64 {
        ((self.next)() >> 11) as f64 / (1u64 << 53) as f64
    }

    fn pick<T: Copy>(&mut self, xs: &[T]) -> T {
        xs[((self.next)() % xs.len() as u64) as usize]
    }

    /// A coordinate in `lo..hi`: uniform, on a sample centre (of this `n` or another), on a
    /// 1/64 grid, or next to a sample centre.
    fn coord(&mut self, lo: f64, hi: f64, n: u32, kind: u64) -> f64 {
        let u = lo + (hi - lo) * self.unit();
        let m = self.pick(&[n, n, 1, 2, 3, 4, 8]) as f64;
        let centre = ((u * m - 0.5).round() + 0.5) / m;
        match kind {
            0 => u,
            1 => centre,
            2 => (u * 64.0).round() / 64.0,
            _ => centre + self.pick(&[1e-15, -1e-15, 1e-12, -1e-12, 1e-9, -3e-7, 2e-5]),
        }
    }

    fn vertex(&mut self, n: u32, kind: u64) -> DVec2 {
        let (w, h) = (W as f64, H as f64);
        DVec2::new(
            self.coord(-2.0, w + 2.0, n, kind),
            self.coord(-2.0, h + 2.0, n, kind),
        )
    }

    /// A triangle of one of the shapes: any, small, sliver, near-horizontal or near-vertical
    /// edge.
    fn triangle(&mut self, n: u32) -> [DVec2; 3] {
        let kind = (self.next)() % 4;
        let a = self.vertex(n, kind);
        let near =
            |g: &mut Self, r: f64| a + DVec2::new(g.unit() * 2.0 - 1.0, g.unit() * 2.0 - 1.0) * r;
        match (self.next)() % 6 {
            0 | 1 => [a, self.vertex(n, kind), self.vertex(n, kind)],
            2 => [a, near(self, 3.0), near(self, 3.0)],
            3 => {
                // A sliver: the third vertex next to the line of the first two.
                let b = self.vertex(n, kind);
                let t = self.unit();
                let off = self.pick(&[1e-12, 1e-6, 1e-3, 0.05]);
                let d = (b - a).perp().normalize_or_zero() * off;
                [a, b, a + (b - a) * t + d]
            }
            4 => {
                let b = DVec2::new(
                    self.coord(-2.0, W as f64 + 2.0, n, kind),
                    a.y + self.pick(&[0.0, 1e-14, -1e-10, 1e-6, 1e-3]),
                );
                [a, b, self.vertex(n, kind)]
            }
            _ => {
                let b = DVec2::new(
                    a.x + self.pick(&[0.0, 1e-14, -1e-10, 1e-6, 1e-3]),
                    self.coord(-2.0, H as f64 + 2.0, n, kind),
                );
                [a, b, self.vertex(n, kind)]
            }
        }
    }

    /// A depth plane: varying, constant (ties broken by surface), or crossing zero.
    fn plane(&mut self) -> [f64; 3] {
        match (self.next)() % 3 {
            0 => [0.0, 0.0, 0.5],
            1 => [self.unit() * 0.02 - 0.01, self.unit() * 0.02 - 0.01, 0.3],
            _ => [self.unit() * 0.2 - 0.1, self.unit() * 0.2 - 0.1, 0.05],
        }
    }
}

/// `depth_piece` and `for_samples_in` by runs give the spans' grids and samples, bit for bit,
/// on ≥ 100 000 random pieces, in both copies; a run is the brute-force set of samples of
/// its row that pass every `inside` test.
#[test]
fn runs_are_the_span_coverage() {
    let mut g = Gen {
        next: crate::tests::xorshift(0x5851_f42d_4c95_7f2du64),
    };
    let (mut pieces, mut by_runs, mut drawn, mut runs_seen) = (0u64, 0u64, 0u64, 0u64);
    let mut avx2_runs = 0u64;
    let mut case = 0u64;
    while pieces < 100_000 {
        case += 1;
        let n = 1 + (case % 8) as u32;
        // The tile: the whole W × H, or a part of it (clipping columns and rows).
        let rect = if case.is_multiple_of(3) {
            let (x0, y0) = ((g.next)() as u32 % (W / 2), (g.next)() as u32 % (H / 2));
            let (x1, y1) = (
                x0 + 1 + (g.next)() as u32 % (W - x0),
                y0 + 1 + (g.next)() as u32 % (H - y0),
            );
            Region::new(x0, y0, x1.min(W), y1.min(H))
        } else {
            Region::new(0, 0, W, H)
        };
        let vp = Region::new(0, 0, W, H);
        let wn = rect.width() as usize * n as usize;
        let len = rect.pixels() as usize * (n * n) as usize;
        let kx = rect.x0 as i64 * n as i64;
        let persp = case.is_multiple_of(2);
        let (mut zd_s, mut zs_s) = (vec![f32::INFINITY; len], vec![u32::MAX; len]);
        let (mut zd_r, mut zs_r) = (zd_s.clone(), zs_s.clone());
        let (mut zd_a, mut zs_a) = (zd_s.clone(), zs_s.clone());
        // A few pieces a grid, some sharing an edge with the one before.
        let mut prev: Option<[DVec2; 3]> = None;
        for t in 0..1 + (g.next)() % 4 {
            let v = match prev {
                Some(p) if (g.next)().is_multiple_of(2) => {
                    let kind = (g.next)() % 4;
                    [p[1], p[0], g.vertex(n, kind)]
                }
                _ => g.triangle(n),
            };
            prev = Some(v);
            let plane = g.plane();
            let Some(st) = piece(t as u32 * 7 + (case % 3) as u32, v, plane) else {
                continue;
            };
            pieces += 1;
            let clip = spans::clip_in(&st, vp, rect);
            let ok = Runs::<false>::clipped(&st, n, clip.0, clip.1).map(|r| r.collect());
            by_runs += u64::from(ok.is_some());
            // Both copies' runs, each exactly its row's samples in the searched range that
            // pass `inside`.
            #[cfg(target_arch = "x86_64")]
            if soltex_noise::lanes::Isa::avx2() {
                // Safety: the CPU supports avx2 (checked just above).
                let avx2 = unsafe { runs_avx2(&st, n, clip) };
                assert_eq!(avx2.is_some(), ok.is_some(), "case {case}: {v:?}");
                avx2_runs += check_runs(&st, n, clip, avx2.unwrap_or_default(), case, v);
            }
            runs_seen += check_runs(&st, n, clip, ok.unwrap_or_default(), case, v);
            let grid = (rect, n, kx, wn);
            depth_piece::<false>(&st, persp, grid, clip, false, &mut zd_s, &mut zs_s);
            depth_piece::<false>(&st, persp, grid, clip, true, &mut zd_r, &mut zs_r);
            #[cfg(target_arch = "x86_64")]
            if soltex_noise::lanes::Isa::avx2() {
                // Safety: the CPU supports avx2 (checked just above).
                unsafe { depth_piece_avx2(&st, persp, grid, clip, &mut zd_a, &mut zs_a) };
            } else {
                depth_piece::<false>(&st, persp, grid, clip, true, &mut zd_a, &mut zs_a);
            }
            #[cfg(not(target_arch = "x86_64"))]
            depth_piece::<false>(&st, persp, grid, clip, true, &mut zd_a, &mut zs_a);
            // The layer pass visits the same samples in the same order.
            let (mut want, mut got) = (Vec::new(), Vec::new());
            for_samples_in::<false>(&st, rect, n, clip, false, |g, p, s, x, y| {
                want.push((g, p, s, x.to_bits(), y.to_bits()))
            });
            for_samples_in::<false>(&st, rect, n, clip, true, |g, p, s, x, y| {
                got.push((g, p, s, x.to_bits(), y.to_bits()))
            });
            assert_eq!(
                got, want,
                "case {case}, piece {t}: {v:?}, n = {n}, {rect:?}"
            );
            drawn += want.len() as u64;
        }
        let bits = |d: &[f32]| d.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(
            (bits(&zd_r), &zs_r),
            (bits(&zd_s), &zs_s),
            "case {case}, n = {n}"
        );
        assert_eq!(
            (bits(&zd_a), &zs_a),
            (bits(&zd_s), &zs_s),
            "case {case}, avx2"
        );
    }
    eprintln!(
        "{by_runs} of {pieces} pieces by runs, {runs_seen} runs ({avx2_runs} in AVX2), {drawn} samples"
    );
    #[cfg(target_arch = "x86_64")]
    if soltex_noise::lanes::Isa::avx2() {
        assert_eq!(avx2_runs, runs_seen);
    }
    // Most pieces take the runs, and they draw (a test of a path that never runs or never
    // draws would pass on anything).
    assert!(by_runs * 10 > pieces * 6, "{by_runs} of {pieces} by runs");
    assert!(
        runs_seen > 500_000 && drawn > 5_000_000,
        "{runs_seen} runs, {drawn} samples"
    );
}

/// Checks that each of `runs` is exactly its row's samples in the tile's columns `clip.0`
/// that pass every `inside` test; the number of runs.
fn check_runs(
    st: &Piece,
    n: u32,
    clip: ((u32, u32), (u32, u32)),
    runs: Vec<Run>,
    case: u64,
    v: [DVec2; 3],
) -> u64 {
    let (c0, c1) = (clip.0.0 as i64 * n as i64, clip.0.1 as i64 * n as i64);
    for r in &runs {
        let kept: Vec<i64> = (c0..c1)
            .filter(|&k| {
                // `outer_sample`'s sample position: (k + ½)·(1/n).
                let sx = (k as f64 + 0.5) * (1.0 / n as f64);
                st.edges.iter().all(|e| inside(e, sx, r.sy))
            })
            .collect();
        assert_eq!(
            kept,
            (r.k0..=r.k1).collect::<Vec<_>>(),
            "case {case}: {v:?}"
        );
    }
    runs.len() as u64
}
