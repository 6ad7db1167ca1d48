//! Tests of model loading: OBJ and glTF fixtures, broken and hostile files (errors naming the
//! path), URIs, node graphs and limits.

use super::*;
use std::path::PathBuf;

/// Loads through a sandbox over the fixtures and the scratch folders.
fn load(path: &Path) -> Result<Mesh, MeshError> {
    let roots = [
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data"),
        std::env::temp_dir(),
    ];
    load_model(path, &Sandbox::new(roots))
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// A fresh scratch folder under the target dir for files a test writes.
fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("soltex-mesh-{}-{test}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, bytes).expect("write fixture");
    p
}

fn assert_outward_closed(m: &Mesh, centre: Vec3) {
    for t in &m.tris {
        let [a, b, c] = t.v.map(|i| m.positions[i as usize]);
        let g = (b - a).cross(c - a);
        let mid = (a + b + c) / 3.0;
        assert!(g.dot(mid - centre) > 0.0, "triangle {t:?} winds inward");
    }
    for n in &m.normals {
        assert!((n.length() - 1.0).abs() < 1e-5);
    }
}

#[test]
fn obj_tetrahedron_without_normals() {
    let m = load(&data("tetra.obj")).expect("loads");
    assert_eq!(m.positions.len(), 4);
    assert_eq!(m.tris.len(), 4);
    assert_eq!(m.face_count, 4);
    assert_outward_closed(&m, Vec3::splat(0.25));
    // Computed smooth normals point away from the centre.
    for (n, p) in m.normals.iter().zip(&m.positions) {
        assert!(n.dot(*p - Vec3::splat(0.25)) > 0.0, "{n} at {p}");
    }
    // The origin corner's normal is the area-weighted mean of −x, −y, −z faces.
    assert!((m.normals[0] - Vec3::splat(-1.0).normalize()).length() < 1e-6);
}

#[test]
fn obj_quad_with_normals_is_one_face() {
    let m = load(&data("quad_normals.obj")).expect("loads");
    assert_eq!(m.tris.len(), 2);
    assert_eq!(m.face_count, 1);
    assert!(m.tris.iter().all(|t| t.face == 1));
    assert!(m.normals.iter().all(|&n| n == Vec3::Z));
}

#[test]
fn obj_objects_merge_and_polygons_fan() {
    let m = load(&data("mixed.obj")).expect("loads");
    assert_eq!(m.face_count, 2);
    assert_eq!(m.tris.len(), 4);
    let faces: Vec<u32> = m.tris.iter().map(|t| t.face).collect();
    assert_eq!(faces, vec![1, 2, 2, 2]);
    assert_eq!(m.bounds().map(|b| b.1.z), Some(2.0));
    // Upper-case extension works too.
    let dir = scratch("upper");
    let p = write(
        &dir,
        "TETRA.OBJ",
        &std::fs::read(data("tetra.obj")).unwrap(),
    );
    assert_eq!(load(&p).expect("loads").tris.len(), 4);
}

#[test]
fn gltf_node_transforms_apply() {
    let m = load(&data("quad.gltf")).expect("loads");
    // Node 2 is not in the scene: only one quad.
    assert_eq!(m.tris.len(), 2);
    assert_eq!(m.face_count, 2);
    // (1,1,0) → scale (2,3,1) → rotate 90° about y → translate (10,0,0) = (10,3,−2).
    let want = Vec3::new(10.0, 3.0, -2.0);
    assert!(
        m.positions.iter().any(|p| (*p - want).length() < 1e-5),
        "{:?}",
        m.positions
    );
    for n in &m.normals {
        assert!((*n - Vec3::X).length() < 1e-5, "normal {n}");
    }
    let (lo, hi) = m.bounds().unwrap();
    assert!((lo - Vec3::new(10.0, 0.0, -2.0)).length() < 1e-5, "{lo}");
    assert!((hi - Vec3::new(10.0, 3.0, 0.0)).length() < 1e-5, "{hi}");
}

#[test]
fn glb_matrix_and_computed_normals() {
    let m = load(&data("tetra.glb")).expect("loads");
    assert_eq!(m.tris.len(), 4);
    assert_eq!(m.face_count, 4);
    let (lo, hi) = m.bounds().unwrap();
    assert_eq!(lo, Vec3::new(0.0, 5.0, 0.0));
    assert_eq!(hi, Vec3::new(1.0, 6.0, 1.0));
    let centre = Vec3::new(0.25, 5.25, 0.25);
    assert_outward_closed(&m, centre);
    for (n, p) in m.normals.iter().zip(&m.positions) {
        assert!(n.dot(*p - centre) > 0.0);
    }
}

#[test]
fn errors_name_the_path() {
    let dir = scratch("errors");
    // Missing file.
    let missing = dir.join("nope.obj");
    let e = load(&missing).unwrap_err();
    assert!(matches!(e, MeshError::Io { .. }), "{e:?}");
    assert!(e.to_string().contains("nope.obj"), "{e}");
    // Unknown extension.
    let e = load(&write(&dir, "model.stl", b"solid")).unwrap_err();
    assert!(matches!(e, MeshError::UnknownFormat { .. }));
    assert!(e.to_string().contains("model.stl"));
    let e = load(&write(&dir, "noext", b"v 0 0 0")).unwrap_err();
    assert!(matches!(e, MeshError::UnknownFormat { .. }));
    // NaN coordinate.
    let p = write(&dir, "nan.obj", b"v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n");
    let e = load(&p).unwrap_err();
    assert!(e.to_string().contains("nan.obj"), "{e}");
    let p = write(&dir, "inf.obj", b"v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n");
    assert!(load(&p).is_err());
    // Bad index.
    let p = write(
        &dir,
        "badindex.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n",
    );
    let e = load(&p).unwrap_err();
    assert!(e.to_string().contains("badindex.obj"), "{e}");
    // Empty.
    let p = write(&dir, "empty.obj", b"# nothing\nv 0 0 0\n");
    let e = load(&p).unwrap_err();
    assert!(e.to_string().contains("no triangles"), "{e}");
    // Garbage.
    let p = write(&dir, "garbage.obj", b"v 0 zero 0\nf 1 2 3\n");
    assert!(load(&p).is_err());
    // Truncated GLB.
    let glb = std::fs::read(data("tetra.glb")).unwrap();
    for cut in [0, 5, 12, 30, glb.len() / 2, glb.len() - 4] {
        let p = write(&dir, "cut.glb", &glb[..cut]);
        let e = load(&p).unwrap_err();
        assert!(e.to_string().contains("cut.glb"), "{cut}: {e}");
    }
    // Not JSON at all.
    let p = write(&dir, "junk.gltf", b"{ not json");
    assert!(matches!(load(&p).unwrap_err(), MeshError::Parse { .. }));
    // A directory with a model's name: refused by the sandbox.
    std::fs::create_dir_all(dir.join("dir.obj")).unwrap();
    assert!(matches!(
        load(&dir.join("dir.obj")).unwrap_err(),
        MeshError::Refused {
            why: Refusal::NotRegular(soltex_sandbox::FileKind::Directory),
            ..
        }
    ));
}

#[test]
fn gltf_semantic_errors() {
    let dir = scratch("gltf");
    let src = std::fs::read_to_string(data("quad.gltf")).unwrap();
    // Lines are not drawn.
    let lines = src.replace("\"mode\": 4", "\"mode\": 1");
    assert_ne!(lines, src);
    let e = load(&write(&dir, "lines.gltf", lines.as_bytes())).unwrap_err();
    assert!(matches!(e, MeshError::Unsupported { .. }), "{e:?}");
    assert!(
        e.to_string().contains("lines.gltf") && e.to_string().contains("Lines"),
        "{e}"
    );
    // Indices beyond the 4 vertices: read the index accessor from the normal bytes
    // (1.0f32 = 0x3F80_0000 gives the u16 index 16256).
    let bad = src.replace("\"bufferView\": 2,", "\"bufferView\": 1,");
    assert_ne!(bad, src);
    let e = load(&write(&dir, "badindex.gltf", bad.as_bytes())).unwrap_err();
    assert!(matches!(e, MeshError::Invalid { .. }), "{e:?}");
    assert!(e.to_string().contains("badindex.gltf"), "{e}");
    // Missing external buffer.
    let ext = src.replacen("\"uri\": \"data:", "\"uri\": \"missing.bin\", \"x\": \"", 1);
    let e = load(&write(&dir, "ext.gltf", ext.as_bytes())).unwrap_err();
    assert!(e.to_string().contains("ext.gltf"), "{e}");
    // NaN node transform.
    let nan = src.replace(
        "\"translation\": [\n    10,",
        "\"translation\": [\n    1e39,",
    );
    assert_ne!(nan, src);
    let e = load(&write(&dir, "nan.gltf", nan.as_bytes()));
    assert!(e.is_err(), "{e:?}");
}

/// Every number of the fixtures replaced in turn by hostile values: loading must give
/// a mesh or an error, never a panic.
#[test]
fn mutated_gltf_never_panics() {
    let dir = scratch("mutate");
    let src = std::fs::read_to_string(data("quad.gltf")).unwrap();
    let bytes = src.as_bytes();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i].is_ascii_digit() && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric()) {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_digit() || bytes[i] == b'.') {
                i += 1;
            }
            spans.push((start, i));
        } else {
            i += 1;
        }
    }
    assert!(spans.len() > 30, "{}", spans.len());
    let path = dir.join("m.gltf");
    for &(a, b) in &spans {
        for v in [
            "0",
            "1",
            "3",
            "7",
            "13",
            "4294967295",
            "99999999999",
            "1e30",
        ] {
            let mutated = format!("{}{v}{}", &src[..a], &src[b..]);
            std::fs::write(&path, &mutated).unwrap();
            let r = std::panic::catch_unwind(|| load(&path));
            assert!(
                r.is_ok(),
                "panic with {v} at {a}: {}",
                &src[a.saturating_sub(40)..b]
            );
        }
    }
    // OBJ numbers likewise.
    let src = std::fs::read_to_string(data("mixed.obj")).unwrap();
    let path = dir.join("m.obj");
    for (k, ch) in src.char_indices() {
        if !ch.is_ascii_digit() {
            continue;
        }
        for v in ["0", "-9", "99999999999", "nan", "1e39", "x"] {
            let mutated = format!("{}{v}{}", &src[..k], &src[k + 1..]);
            std::fs::write(&path, &mutated).unwrap();
            let r = std::panic::catch_unwind(|| load(&path));
            assert!(r.is_ok(), "OBJ panic with {v} at {k}");
        }
    }
    // And the GLB truncated or corrupted at every byte.
    let glb = std::fs::read(data("tetra.glb")).unwrap();
    let path = dir.join("m.glb");
    for k in 0..glb.len() {
        let mut g = glb.clone();
        g[k] ^= 0xA5;
        std::fs::write(&path, &g).unwrap();
        let r = std::panic::catch_unwind(|| load(&path));
        assert!(r.is_ok(), "panic with byte {k} flipped");
    }
}

#[test]
fn a_missing_gltf_buffer_is_named() {
    let dir = scratch("buffer");
    let text = std::fs::read_to_string(data("quad.gltf")).expect("fixture");
    let start = text.find("data:application").expect("embedded buffer");
    let end = start + text[start..].find('"').expect("end of uri");
    let broken = format!("{}no-such-buffer.bin{}", &text[..start], &text[end..]);
    let p = write(&dir, "nobuf.gltf", broken.as_bytes());
    let e = load(&p).unwrap_err();
    assert!(matches!(e, MeshError::Io { .. }), "{e:?}");
    let msg = e.to_string();
    assert!(
        msg.contains("nobuf.gltf") && msg.contains("'no-such-buffer.bin'"),
        "{msg}"
    );
}

/// The fixture quad's embedded buffer (a base64 `data:` URI, 108 bytes) and its raw bytes.
fn quad_buffer() -> (String, Vec<u8>) {
    let text = std::fs::read_to_string(data("quad.gltf")).expect("fixture");
    let start = text.find("data:application").expect("embedded buffer");
    let end = start + text[start..].find('"').expect("end of uri");
    let uri = text[start..end].to_string();
    let b64 = &uri[uri.find(',').unwrap() + 1..];
    (uri.clone(), base64::decode(b64).unwrap())
}

/// A glTF document drawing the fixture's quad: `nodes` and the scene's root list given, the
/// one buffer at `uri`.
fn quad_doc(nodes: &str, roots: &str, uri: &str) -> String {
    format!(
        r#"{{"asset": {{"version": "2.0"}}, "scene": 0, "scenes": [{{"nodes": {roots}}}],
  "nodes": {nodes},
  "meshes": [{{"primitives": [{{"attributes": {{"POSITION": 0, "NORMAL": 1}}, "indices": 2, "mode": 4}}]}}],
  "buffers": [{{"byteLength": 108, "uri": "{uri}"}}],
  "bufferViews": [{{"buffer": 0, "byteOffset": 0, "byteLength": 48}},
    {{"buffer": 0, "byteOffset": 48, "byteLength": 48}},
    {{"buffer": 0, "byteOffset": 96, "byteLength": 12}}],
  "accessors": [{{"bufferView": 0, "componentType": 5126, "count": 4, "type": "VEC3", "min": [0, 0, 0], "max": [1, 1, 0]}},
    {{"bufferView": 1, "componentType": 5126, "count": 4, "type": "VEC3"}},
    {{"bufferView": 2, "componentType": 5123, "count": 6, "type": "SCALAR"}}]}}"#
    )
}

fn one_quad(uri: &str) -> String {
    quad_doc(r#"[{"mesh": 0}]"#, "[0]", uri)
}

fn mkfifo(p: &Path) {
    use std::os::unix::ffi::OsStrExt;
    let c = std::ffi::CString::new(p.as_os_str().as_bytes()).unwrap();
    let _ = std::fs::remove_file(p);
    // SAFETY: a valid NUL-terminated path; mkfifo only creates the node.
    assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
}

/// Runs `f` on another thread; fails instead of hanging when it takes more than 10 s.
fn within_10s<T: Send + 'static>(f: impl FnOnce() -> T + Send + 'static) -> T {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(f());
    });
    rx.recv_timeout(std::time::Duration::from_secs(10))
        .expect("the load blocked or took more than 10 s")
}

fn refusal(e: MeshError) -> Refusal {
    match e {
        MeshError::Refused { why, .. } => why,
        other => panic!("expected a refusal, got {other:?}"),
    }
}

#[test]
fn an_mtllib_is_never_opened() {
    let dir = scratch("mtllib");
    // A FIFO: opening it would block for ever (no writer).
    mkfifo(&dir.join("pipe.mtl"));
    let text =
        b"mtllib pipe.mtl\nmtllib /etc/passwd\nusemtl x\nv 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";
    let p = write(&dir, "mat.obj", text);
    let m = within_10s(move || load(&p)).expect("loads, materials ignored");
    assert_eq!(m.tris.len(), 1);
}

#[test]
fn gltf_buffers_go_through_the_sandbox() {
    let dir = scratch("bufsandbox");
    let root = dir.join("root");
    std::fs::create_dir_all(root.join("sub dir")).unwrap();
    let (data_uri, raw) = quad_buffer();
    std::fs::write(dir.join("secret.bin"), &raw).unwrap();
    std::fs::write(root.join("sub dir/q.bin"), &raw).unwrap();
    mkfifo(&root.join("pipe.bin"));
    let sb = Sandbox::new([&root]);
    let model = |name: &str, uri: &str| {
        let p = root.join(name);
        std::fs::write(&p, one_quad(uri)).unwrap();
        p
    };
    // Allowed: the embedded buffer, a percent-encoded relative path, file: URIs in the root.
    assert!(load_model(&model("a.gltf", &data_uri), &sb).is_ok());
    assert!(load_model(&model("b.gltf", "sub%20dir/q.bin"), &sb).is_ok());
    let abs = root.canonicalize().unwrap().join("sub dir/q.bin");
    let file_uri = format!("file://{}", abs.display()).replace(' ', "%20");
    assert!(
        load_model(&model("c.gltf", &file_uri), &sb).is_ok(),
        "{file_uri}"
    );
    let file_uri = format!("file://localhost{}", abs.display()).replace(' ', "%20");
    assert!(load_model(&model("c2.gltf", &file_uri), &sb).is_ok());
    // `..` out of the root, also percent-encoded.
    for uri in [
        "../secret.bin",
        "%2e%2e/secret.bin",
        "sub%20dir/../../secret.bin",
    ] {
        let e = load_model(&model("d.gltf", uri), &sb).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(refusal(e), Refusal::Outside { .. }), "{uri}");
        assert!(
            msg.contains("d.gltf") && msg.contains(&format!("its buffer 0 '{uri}'")),
            "{msg}"
        );
    }
    // Absolute paths and file:///etc/passwd.
    for uri in ["/etc/passwd", "file:///etc/passwd", "file:/etc/passwd"] {
        let e = load_model(&model("e.gltf", uri), &sb).unwrap_err();
        assert!(matches!(refusal(e), Refusal::Outside { .. }), "{uri}");
    }
    // A FIFO buffer is refused without blocking; /dev/zero and /proc never read.
    let (p, sb2) = (model("f.gltf", "pipe.bin"), sb.clone());
    let e = within_10s(move || load_model(&p, &sb2)).unwrap_err();
    assert_eq!(
        refusal(e),
        Refusal::NotRegular(soltex_sandbox::FileKind::Fifo)
    );
    let e = load_model(&model("g.gltf", "/dev/zero"), &sb).unwrap_err();
    assert_eq!(
        refusal(e),
        Refusal::NotRegular(soltex_sandbox::FileKind::CharDevice)
    );
    let e = load_model(&model("h.gltf", "/proc/self/environ"), &sb).unwrap_err();
    assert!(matches!(refusal(e), Refusal::Pseudo { .. }));
    // A directory.
    let e = load_model(&model("i.gltf", "sub%20dir"), &sb).unwrap_err();
    assert_eq!(
        refusal(e),
        Refusal::NotRegular(soltex_sandbox::FileKind::Directory)
    );
}

#[test]
fn gltf_uris_that_are_malformed_or_unsupported() {
    let dir = scratch("uris");
    let sb = Sandbox::new([&dir]);
    let model = |name: &str, uri: &str| {
        let p = dir.join(name);
        std::fs::write(&p, one_quad(uri)).unwrap();
        load_model(&p, &sb)
    };
    let e = model("a.gltf", "data:application/octet-stream;base64").unwrap_err();
    assert!(matches!(e, MeshError::Parse { .. }), "{e:?}");
    assert!(e.to_string().contains("(a data: URI) has no ','"), "{e}");
    let e = model("b.gltf", "data:application/octet-stream;base64,@@@@").unwrap_err();
    assert!(
        matches!(e, MeshError::Parse { .. }) && e.to_string().contains("invalid base64"),
        "{e}"
    );
    // Not base64: percent-decoded bytes (too short for the buffer here).
    let e = model("c.gltf", "data:,abc").unwrap_err();
    assert!(matches!(e, MeshError::Parse { .. }), "{e:?}");
    let e = model("d.gltf", "file://example.com/etc/passwd").unwrap_err();
    assert!(
        matches!(e, MeshError::Unsupported { .. }) && e.to_string().contains("example.com"),
        "{e}"
    );
    let e = model("e.gltf", "https://example.com/q.bin").unwrap_err();
    assert!(
        matches!(e, MeshError::Unsupported { .. }) && e.to_string().contains("'https:'"),
        "{e}"
    );
    let e = model("f.gltf", "a%00b.bin").unwrap_err();
    assert!(e.to_string().contains("NUL"), "{e}");
    // Percent-decoding to bytes that are not UTF-8 is a path like any other (missing).
    let e = model("g.gltf", "%ff%fe.bin").unwrap_err();
    assert!(matches!(e, MeshError::Io { .. }), "{e:?}");
}

#[test]
fn a_dag_of_shared_nodes_is_refused_quickly() {
    let dir = scratch("dag");
    let (uri, _) = quad_buffer();
    // 30 levels; each node names the next one twice (2^30 paths if walked naively).
    let mut nodes: Vec<String> = (0..30)
        .map(|i| format!(r#"{{"children": [{}, {}]}}"#, i + 1, i + 1))
        .collect();
    nodes.push(r#"{"mesh": 0}"#.to_string());
    let twice = dir.join("twice.gltf");
    std::fs::write(
        &twice,
        quad_doc(&format!("[{}]", nodes.join(",")), "[0]", &uri),
    )
    .unwrap();
    // 30 levels of two nodes, each naming both nodes of the next level.
    let mut nodes: Vec<String> = Vec::new();
    for level in 0..30 {
        let next = 2 * (level + 1);
        for _ in 0..2 {
            nodes.push(format!(r#"{{"children": [{next}, {}]}}"#, next + 1));
        }
    }
    nodes.push(r#"{"mesh": 0}"#.to_string());
    nodes.push(r#"{"mesh": 0}"#.to_string());
    let dag = dir.join("dag.gltf");
    std::fs::write(
        &dag,
        quad_doc(&format!("[{}]", nodes.join(",")), "[0, 1]", &uri),
    )
    .unwrap();
    for p in [twice, dag] {
        let t0 = std::time::Instant::now();
        let q = p.clone();
        let e = within_10s(move || load(&q)).unwrap_err();
        assert!(t0.elapsed().as_secs_f64() < 2.0, "{:?}", t0.elapsed());
        assert!(
            matches!(e, MeshError::Parse { .. })
                && e.to_string().contains("more than once")
                && e.to_string().contains(&p.display().to_string()),
            "{e}"
        );
    }
    // A cycle, and a root listed twice, likewise.
    let cycle = dir.join("cycle.gltf");
    let nodes = r#"[{"children": [1]}, {"children": [0], "mesh": 0}]"#;
    std::fs::write(&cycle, quad_doc(nodes, "[0]", &uri)).unwrap();
    assert!(load(&cycle).is_err());
    let roots = dir.join("roots.gltf");
    std::fs::write(&roots, quad_doc(r#"[{"mesh": 0}]"#, "[0, 0]", &uri)).unwrap();
    assert!(load(&roots).is_err());
    // The same tree without sharing loads (one quad per leaf).
    let tree = dir.join("tree.gltf");
    let nodes = r#"[{"children": [1, 2]}, {"mesh": 0}, {"mesh": 0, "translation": [5, 0, 0]}]"#;
    std::fs::write(&tree, quad_doc(nodes, "[0]", &uri)).unwrap();
    assert_eq!(load(&tree).expect("a tree loads").tris.len(), 4);
}

/// Found by the fuzz target: a GLB header whose length is less than the header's 12 bytes
/// made gltf 1.4 subtract with overflow.
#[test]
fn a_glb_length_below_its_header_is_an_error() {
    let glb = std::fs::read(data("tetra.glb")).unwrap();
    let sb = Sandbox::new(Vec::<PathBuf>::new());
    for declared in [0u32, 1, 11] {
        let mut g = glb.clone();
        g[8..12].copy_from_slice(&declared.to_le_bytes());
        let e = parse_model(Path::new("h.glb"), Format::Gltf, &g, &sb).unwrap_err();
        assert!(
            matches!(e, MeshError::Parse { .. }) && e.to_string().contains("GLB header"),
            "{e}"
        );
    }
}

#[test]
fn a_model_outside_the_sandbox_is_refused_before_its_format() {
    let dir = scratch("outside");
    let root = dir.join("root");
    std::fs::create_dir_all(&root).unwrap();
    let sb = Sandbox::new([&root]);
    for p in ["/etc/passwd", "/dev/zero", "/proc/self/environ"] {
        let e = load_model(Path::new(p), &sb).unwrap_err();
        assert!(matches!(e, MeshError::Refused { .. }), "{p}: {e:?}");
        assert!(e.to_string().contains(p), "{e}");
    }
    let p = write(&dir, "x.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
    std::os::unix::fs::symlink(&p, root.join("link.obj")).unwrap();
    let e = load_model(&root.join("link.obj"), &sb).unwrap_err();
    assert!(e.to_string().contains("leads to"), "{e}");
    // Widened, it loads.
    let wide = Sandbox::new([root.clone(), dir.clone()]);
    assert!(load_model(&root.join("link.obj"), &wide).is_ok());
}

#[test]
fn fill_normals_normalises_once_and_gives_what_it_gave() {
    // The rule before normalising once (session 7): a normal is unusable if it normalises to
    // zero or is not finite; any unusable one means computed normals under the usable ones.
    fn before(mesh: &mut Mesh, given: Option<Vec<Vec3>>) {
        let given = given.filter(|g| g.len() == mesh.positions.len());
        let needs_computed = given.as_ref().is_none_or(|g| {
            g.iter()
                .any(|n| n.normalize_or_zero() == Vec3::ZERO || !n.is_finite())
        });
        if needs_computed {
            mesh.compute_smooth_normals();
        } else {
            mesh.normals = vec![Vec3::ZERO; mesh.positions.len()];
        }
        if let Some(g) = given {
            for (n, f) in mesh.normals.iter_mut().zip(g) {
                let f = f.normalize_or_zero();
                if f != Vec3::ZERO && f.is_finite() {
                    *n = f;
                }
            }
        }
    }
    let specials = [
        0.0,
        -0.0,
        1.0,
        -3.5,
        1e-20,
        1e-40,
        1e-45,
        1e19,
        1e20,
        3e38,
        f32::MAX,
        f32::INFINITY,
        f32::NEG_INFINITY,
        f32::NAN,
    ];
    let mut state = 0x1234_5678_9ABC_DEF1u64;
    let mut pick = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        specials[(state % specials.len() as u64) as usize]
    };
    let bits = |m: &Mesh| -> Vec<[u32; 3]> {
        m.normals
            .iter()
            .map(|n| n.to_array().map(f32::to_bits))
            .collect()
    };
    let tetra = load(&data("tetra.obj")).unwrap();
    for k in 0..3000 {
        // Mostly usable normals with now and then a special one, and all-special sets.
        let given: Vec<Vec3> = (0..tetra.positions.len())
            .map(|_| {
                if k % 3 == 0 || pick().is_finite() && pick() != 0.0 {
                    Vec3::new(pick(), pick(), pick())
                } else {
                    Vec3::new(1.0, pick().clamp(-2.0, 2.0), 0.5)
                }
            })
            .collect();
        let given = if k % 50 == 0 { None } else { Some(given) };
        let (mut a, mut b) = (tetra.clone(), tetra.clone());
        fill_normals(&mut a, given.clone());
        before(&mut b, given.clone());
        assert_eq!(bits(&a), bits(&b), "{given:?}");
    }
}
