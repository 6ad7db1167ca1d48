//! Timed example: one sphere of about a million triangles written as OBJ (with and without
//! `vn` lines) and as GLB, each loaded through [`soltex_mesh::load::parse_model`] from memory,
//! beside `tobj`'s own parse of the same OBJ bytes (what the loader cannot make faster).
//! Rounds are interleaved and the median and the least CPU time of each are printed, so every
//! ratio comes from one run.
//!
//! `cargo run --release -p soltex-mesh --example load_speed [-- ROUNDS [SLICES [CASE]]]`
//! (SLICES × SLICES/2 × 2 triangles; CASE: run only the case of that name).

use soltex_mesh::Mesh;
use soltex_mesh::load::{Format, parse_model};
use soltex_sandbox::Sandbox;
use std::fmt::Write as _;
use std::path::Path;

fn obj_text(m: &Mesh, normals: bool) -> String {
    let mut s = String::with_capacity(m.positions.len() * 80 + m.tris.len() * 40);
    for p in &m.positions {
        writeln!(s, "v {:.6} {:.6} {:.6}", p.x, p.y, p.z).unwrap();
    }
    if normals {
        for n in &m.normals {
            writeln!(s, "vn {:.6} {:.6} {:.6}", n.x, n.y, n.z).unwrap();
        }
    }
    for t in &m.tris {
        let [a, b, c] = t.v.map(|i| i + 1);
        if normals {
            writeln!(s, "f {a}//{a} {b}//{b} {c}//{c}").unwrap();
        } else {
            writeln!(s, "f {a} {b} {c}").unwrap();
        }
    }
    s
}

/// A GLB (JSON chunk + binary chunk) holding `m` as one indexed triangle primitive.
fn glb(m: &Mesh) -> Vec<u8> {
    let mut bin = Vec::new();
    for p in &m.positions {
        for c in p.to_array() {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    let pos_len = bin.len();
    for n in &m.normals {
        for c in n.to_array() {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    let idx_at = bin.len();
    for t in &m.tris {
        for i in t.v {
            bin.extend_from_slice(&i.to_le_bytes());
        }
    }
    let (lo, hi) = m.positions.iter().fold(
        (glam::Vec3::splat(f32::MAX), glam::Vec3::splat(f32::MIN)),
        |(lo, hi), p| (lo.min(*p), hi.max(*p)),
    );
    let nv = m.positions.len();
    let json = format!(
        r#"{{"asset":{{"version":"2.0"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],
"meshes":[{{"primitives":[{{"attributes":{{"POSITION":0,"NORMAL":1}},"indices":2}}]}}],
"buffers":[{{"byteLength":{blen}}}],
"bufferViews":[{{"buffer":0,"byteOffset":0,"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{pos_len},"byteLength":{pos_len}}},{{"buffer":0,"byteOffset":{idx_at},"byteLength":{ilen}}}],
"accessors":[{{"bufferView":0,"componentType":5126,"count":{nv},"type":"VEC3","min":[{},{},{}],"max":[{},{},{}]}},
{{"bufferView":1,"componentType":5126,"count":{nv},"type":"VEC3"}},
{{"bufferView":2,"componentType":5125,"count":{ni},"type":"SCALAR"}}]}}"#,
        lo.x,
        lo.y,
        lo.z,
        hi.x,
        hi.y,
        hi.z,
        blen = bin.len(),
        ilen = bin.len() - idx_at,
        ni = m.tris.len() * 3,
    );
    let mut json = json.into_bytes();
    while json.len() % 4 != 0 {
        json.push(b' ');
    }
    while bin.len() % 4 != 0 {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

fn tobj_alone(bytes: &[u8], single_index: bool) -> usize {
    let opts = tobj::LoadOptions {
        triangulate: false,
        single_index,
        ignore_points: true,
        ignore_lines: true,
    };
    let no_materials = |_: &Path| -> tobj::MTLLoadResult { Err(tobj::LoadError::OpenFileFailed) };
    let (models, _) =
        tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &opts, no_materials).unwrap();
    models.iter().map(|m| m.mesh.indices.len()).sum()
}

/// CPU seconds this process has used (the loaders run on this thread only): steadier than
/// wall time on a loaded machine.
fn cpu_seconds() -> f64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid timespec for the call to fill.
    unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) };
    t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let arg = |i: usize, default: u32| {
        std::env::args()
            .nth(i)
            .and_then(|a| a.parse().ok())
            .unwrap_or(default)
    };
    let (rounds, slices) = (arg(1, 5) as usize, arg(2, 1000));
    // Only the case of this name (for a profiler).
    let only = std::env::args().nth(3).unwrap_or_default();
    let sphere = soltex_mesh::r#gen::sphere(1.0, slices, slices / 2).unwrap();
    let obj_n = obj_text(&sphere, true).into_bytes();
    let obj = obj_text(&sphere, false).into_bytes();
    let glb = glb(&sphere);
    println!(
        "{} triangles, {} vertices; OBJ {:.1} MB (with vn) / {:.1} MB, GLB {:.1} MB",
        sphere.tris.len(),
        sphere.positions.len(),
        obj_n.len() as f64 / 1e6,
        obj.len() as f64 / 1e6,
        glb.len() as f64 / 1e6
    );
    let sandbox = Sandbox::new(Vec::<&Path>::new());
    let load = |name: &str, format, bytes: &[u8]| {
        let m = parse_model(Path::new(name), format, bytes, &sandbox).unwrap();
        assert_eq!(m.tris.len(), sphere.tris.len());
        m.tris.len()
    };
    type Case<'a> = (&'a str, Box<dyn Fn() -> usize + 'a>);
    let cases: Vec<Case> = vec![
        ("glb", Box::new(|| load("m.glb", Format::Gltf, &glb))),
        (
            "obj with vn",
            Box::new(|| load("m.obj", Format::Obj, &obj_n)),
        ),
        ("obj", Box::new(|| load("m.obj", Format::Obj, &obj))),
        ("tobj alone, with vn", Box::new(|| tobj_alone(&obj_n, true))),
        ("tobj alone", Box::new(|| tobj_alone(&obj, true))),
        (
            "tobj, 1 index, with vn",
            Box::new(|| tobj_alone(&obj_n, false)),
        ),
        ("tobj, 1 index", Box::new(|| tobj_alone(&obj, false))),
    ];
    let mut times = vec![Vec::new(); cases.len()];
    for _ in 0..rounds {
        for (i, (_, f)) in cases.iter().enumerate() {
            if !only.is_empty() && cases[i].0 != only {
                continue;
            }
            let t = cpu_seconds();
            std::hint::black_box(f());
            times[i].push(cpu_seconds() - t);
        }
    }
    let glb_s = if times[0].is_empty() {
        f64::NAN
    } else {
        median(&mut times[0].clone())
    };
    for (i, (name, _)) in cases.iter().enumerate() {
        if times[i].is_empty() {
            continue;
        }
        let m = median(&mut times[i]);
        // The fastest round too: on a loaded machine other jobs only ever add time.
        let (least, glb_least) = (
            times[i][0],
            times[0].iter().copied().fold(f64::NAN, f64::min),
        );
        println!(
            "{name:>22}: {:7.1} ms  ({:.2}× glb), fastest {:7.1} ms ({:.2}×)",
            m * 1e3,
            m / glb_s,
            least * 1e3,
            least / glb_least
        );
    }
}
