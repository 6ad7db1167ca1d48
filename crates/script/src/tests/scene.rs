//! Building scenes: the project's scenes, figures and their texture spaces, `uses` modules and
//! their search order, params and `--set`.

use super::*;

/// Every scene of the project's `scenes/` runs (with `shaders-cpu/` as the module directory)
/// and produces at least one image.
#[test]
fn project_scenes_run() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let opts = Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        ..Options::default()
    };
    let mut failures = Vec::new();
    let mut n = 0;
    for dir in ["scenes/report", "scenes/photos", "shaders-cpu"] {
        let Ok(rd) = std::fs::read_dir(root.join(dir)) else {
            continue;
        };
        let mut paths: Vec<_> = rd
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|x| x == "stx"))
            .collect();
        paths.sort();
        for p in paths {
            n += 1;
            let r = Program::load(&p, &opts).and_then(|prog| {
                if !prog.warnings().is_empty() {
                    failures.push(format!("{}: {}", p.display(), prog.warnings().join("\n")));
                }
                let mut m = Mock::default();
                prog.run(&opts, &mut m).map(|_| m)
            });
            match r {
                Ok(m) if dir != "shaders-cpu" && m.scenes.is_empty() => {
                    failures.push(format!("{}: no image", p.display()))
                }
                Ok(_) => {}
                Err(f) => failures.push(f.rendered),
            }
        }
    }
    assert!(n > 0, "no scenes found");
    assert!(
        failures.is_empty(),
        "{n} files, {} failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn a_sphere_scene() {
    let src = "
var s, t: fig;
begin
  s := sphere(10, 16, 8);
  putcolor(s, 120, 0.5, 1);
  setrefl(s, 0, 0.6, 30);
  putnamefig(s, 'BALL  ');
  translate(s, <<5, 0, 0>>);
  t := s;
  perscam(<<0, 10, -100>>, <<0, 0, 0>>, <<0, 1, 0>>, 40);
  point(1, <<0.6, 0.6, 0.6>>, <<1, -1, 1>>);
  point(2, <<0.1, 0.1, 0.1>>, <<0, -1, 0>>);
  point(1, <<0.7, 0.7, 0.7>>, <<1, -2, 1>>);
  diffuse(<<0.3, 0.3, 0.3>>);
  bckcolor(0, 0.75, 1);
  resolution(320, 200);
  antialias(2);
  afftype(4);
  settexture(true);
  bumpfootprint('figure');
  window(<<-10, -10>>, <<10, 10>>);
  viewport(<<0, 0>>, inqmaxviewport);
  draw s, t;
  image;
  clear;
  image;
end.";
    let m = run(src);
    assert_eq!(m.frames, vec![1, 2]);
    let sc = &m.scenes[0];
    assert_eq!(
        sc.figures.len(),
        1,
        "an aliased figure drawn twice is drawn once"
    );
    let f = &sc.figures[0];
    assert_eq!(f.name, "BALL");
    assert!(
        (f.color - glam::Vec3::new(1.0, 0.0, 0.0))
            .abs()
            .max_element()
            < 1e-6
    );
    assert!(f.refl.iter().all(|r| r.w == 0.6 && r.n == 30.0));
    let (lo, hi) = f.mesh.bounds().unwrap();
    assert!(
        (lo.x + 5.0).abs() < 1e-3 && (hi.x - 15.0).abs() < 1e-3,
        "{lo} {hi}"
    );
    assert_eq!(sc.camera.eye, glam::Vec3::new(0.0, 10.0, -100.0));
    assert_eq!(
        sc.camera.projection,
        soltex_scene::Projection::Perspective { fov_y_deg: 40.0 }
    );
    assert_eq!(
        sc.camera.window,
        Some((glam::Vec2::splat(-10.0), glam::Vec2::splat(10.0)))
    );
    assert_eq!(
        sc.camera.viewport,
        Some((glam::Vec2::ZERO, glam::Vec2::ONE))
    );
    assert_eq!(sc.lights.len(), 2);
    assert_eq!(sc.lights[0].number, 1);
    assert_eq!(sc.lights[0].direction, glam::Vec3::new(1.0, -2.0, 1.0));
    assert_eq!(sc.ambient, glam::Vec3::splat(0.3));
    assert!(
        (sc.background - glam::Vec3::new(0.5, 0.5, 1.0))
            .abs()
            .max_element()
            < 1e-6
    );
    assert_eq!(
        (
            sc.settings.width,
            sc.settings.height,
            sc.settings.antialias,
            sc.settings.dither
        ),
        (320, 200, 2, 4)
    );
    assert_eq!(sc.settings.footprint, soltex_scene::Footprint::Figure);
    assert!(sc.flags.texture && !sc.flags.fog);
    assert!(m.programs[0].is_none());
    assert!(m.scenes[1].figures.is_empty());
}

#[test]
fn scene_defaults_and_validation() {
    let m = run("image");
    let sc = &m.scenes[0];
    assert_eq!((sc.settings.width, sc.settings.height), (767, 575));
    assert_eq!(sc.background, glam::Vec3::ZERO);
    let e = err("begin\n  resolution(0, 10)\nend.");
    assert!(e.contains("test.stx:2:3") && e.contains("1..16384"), "{e}");
    assert!(err("antialias(9)").contains("1..8"));
    assert!(
        err("var f: fig; begin f := cube(1); setrefl(f, 7, 1, 1) end.")
            .contains("face 7 does not exist")
    );
    let e = err(
        "function b(x, y, z: real): real; begin end;\nvar f: fig;\nbegin f := cube(1); init_text2(f, 0, 1, 0, 1, 0, 1, b, 1) end.",
    );
    assert!(
        e.contains("test.stx:3:") && e.contains("table size must be 2..256"),
        "{e}"
    );
    let e = err(
        "function b(x, y: real): real; begin end;\nvar f: fig;\nbegin f := cube(1); init_text2(f, 0, 1, 0, 1, 0, 1, b) end.",
    );
    assert!(
        e.contains("test.stx:3:") && e.contains("is expected"),
        "{e}"
    );
    assert!(err("bumpfootprint('nope')").contains("'pixel' or 'figure'"));
    assert!(err("var f: fig; begin f := sphere(-1, 8, 8) end.").contains("test.stx:1:"));
}

#[test]
fn copy_is_deep_and_assignment_aliases() {
    let src = "
var a, b, c: fig;
begin
  a := cube(2); b := a; c := copy(a);
  translate(b, <<10, 0, 0>>);
  putnamefig(a, 'A'); putnamefig(c, 'C');
  draw a, c; image;
  writeln(nbpolygones(a));
end.";
    let m = run(src);
    let figs = &m.scenes[0].figures;
    assert_eq!(figs.len(), 2);
    let (alo, _) = figs[0].mesh.bounds().unwrap();
    let (clo, _) = figs[1].mesh.bounds().unwrap();
    assert!(
        (alo.x - 9.0).abs() < 1e-4 && (clo.x + 1.0).abs() < 1e-4,
        "{alo} {clo}"
    );
    assert_eq!(m.lines, vec!["6"]);
}

#[test]
fn figure_changes_after_draw_show_at_image() {
    let m = run("var a: fig; begin a := cube(2); draw a; translate(a, <<0, 5, 0>>); image end.");
    let (lo, _) = m.scenes[0].figures[0].mesh.bounds().unwrap();
    assert!((lo.y - 4.0).abs() < 1e-4);
}

#[test]
fn extrema_and_texture_space_follow_the_figure() {
    let src = "
var f: fig; xmin, xmax, ymin, ymax, zmin, zmax: vector;
begin
  f := grid(<<0, 0, 0>>, <<10, 0, 0>>, <<0, 20, 0>>, 2, 2);
  extrema(f, xmin, xmax, ymin, ymax, zmin, zmax);
  writeln(projx(xmin), ' ', projx(xmax), ' ', projy(ymax), ' ', projz(zmax));
  init_text(f, projx(xmin), projx(xmax), projy(ymin), projy(ymax), projz(zmin), projz(zmax));
  translate(f, <<100, 0, 0>>);
  rotate(f, <<100, 0, 0>>, 90, <<0, 0, 1>>);
  draw f; image;
end.";
    let m = run(src);
    assert_eq!(m.lines, vec!["0 10 20 0"]);
    let f = &m.scenes[0].figures[0];
    let ts = f.texture.as_ref().unwrap();
    assert_eq!(ts.min, glam::Vec3::ZERO);
    assert_eq!(
        ts.extent,
        glam::Vec3::new(10.0, 20.0, 1.0),
        "a zero extent becomes 1"
    );
    // Every current vertex maps back into the box it had at init_text.
    for p in &f.mesh.positions {
        let q = ts.init_from_world.transform_point3(*p);
        assert!(
            q.x > -1e-3 && q.x < 10.001 && q.y > -1e-3 && q.y < 20.001 && q.z.abs() < 1e-3,
            "{p} -> {q}"
        );
    }
    // The rotation about +z through the origin point moved x onto y.
    let (lo, hi) = f.mesh.bounds().unwrap();
    assert!(
        (hi.x - 100.0).abs() < 1e-3
            && (lo.x + 20.0 - 100.0).abs() < 1e-3
            && (hi.y - 10.0).abs() < 1e-3,
        "{lo} {hi}"
    );
}

#[test]
fn merge_and_generators() {
    let src = "
var a, b, m, l, g, t, cy, co: fig; p: array[1..3] of vector;
begin
  a := cube(1); b := sphere(1, 8, 4); m := merge(a, b);
  p[1] := <<1, 0>>; p[2] := <<2, 1>>; p[3] := <<1, 2>>;
  l := lathe(p, 12);
  g := grid(<<0,0,0>>, <<1,0,0>>, <<0,0,1>>, 4, 3);
  t := torus(5, 1, 12, 8); cy := cylinder(1, 2, 8); co := cone(1, 2, 8);
  writeln(nbpolygones(m) = nbpolygones(a) + nbpolygones(b), ' ', nbpolygones(g));
end.";
    assert_eq!(out(src), vec!["true 12"]);
}

#[test]
fn load_reports_the_path() {
    let f = fails("var f: fig;\nbegin f := load('no/such/model.obj') end.");
    assert_eq!(f.kind, ErrorKind::Io);
    assert!(
        f.rendered.contains("test.stx:2:") && f.rendered.contains("model.obj"),
        "{}",
        f.rendered
    );
}

#[test]
fn uses_search_order() {
    let d = temp_dir("uses");
    write(
        &d,
        "scene/local.stx",
        "module local; function who: alfa; begin who := 'local' end; end.",
    );
    write(
        &d,
        "lib/local.stx",
        "module local; function who: alfa; begin who := 'lib' end; end.",
    );
    write(
        &d,
        "lib/onlylib.stx",
        "module onlylib; function who2: alfa; begin who2 := 'lib' end; end.",
    );
    write(
        &d,
        "shaders/onlylib.stx",
        "module onlylib; function who2: alfa; begin who2 := 'shaders' end; end.",
    );
    write(
        &d,
        "shaders/onlyshaders.stx",
        "module s; function who3: alfa; begin who3 := 'shaders' end; end.",
    );
    let scene = write(
        &d,
        "scene/main.stx",
        "uses 'local.stx', 'onlylib.stx';\nuses 'onlyshaders.stx';\nbegin writeln(who, ' ', who2, ' ', who3) end.",
    );
    let opts = Options {
        lib_dirs: vec![d.join("lib")],
        shaders_dir: Some(d.join("shaders")),
        ..Options::default()
    };
    let m = run_file(&scene, &opts).unwrap_or_else(|f| panic!("{}", f.rendered));
    assert_eq!(m.lines, vec!["local lib shaders"]);
    // Not found: a located error listing where it looked.
    let scene = write(&d, "scene/missing.stx", "uses 'nowhere.stx';\nbegin end.");
    let f = run_file(&scene, &opts).err().unwrap();
    assert_eq!(f.kind, ErrorKind::Scene);
    assert!(
        f.rendered.contains("missing.stx:1:")
            && f.rendered.contains("nowhere.stx")
            && f.rendered.contains("looked in"),
        "{}",
        f.rendered
    );
}

#[test]
fn uses_cycle_is_an_error_naming_the_chain() {
    let d = temp_dir("cycle");
    write(&d, "a.stx", "module a; uses 'b.stx'; end.");
    write(&d, "b.stx", "module b; uses 'a.stx'; end.");
    let scene = write(&d, "main.stx", "uses 'a.stx';\nbegin end.");
    let f = run_file(&scene, &Options::default()).err().unwrap();
    assert!(f.rendered.contains("cycle"), "{}", f.rendered);
    assert!(f.rendered.contains("b.stx:1:"), "{}", f.rendered);
    assert!(
        f.rendered.contains("a.stx → ") && f.rendered.contains("b.stx →"),
        "{}",
        f.rendered
    );
    // A module named twice (a diamond) is loaded once.
    write(&d, "c.stx", "module c; var shared: integer; end.");
    write(&d, "d.stx", "module d; uses 'c.stx'; end.");
    let scene = write(
        &d,
        "diamond.stx",
        "uses 'c.stx', 'd.stx';\nbegin shared := 1; writeln(shared) end.",
    );
    assert_eq!(
        run_file(&scene, &Options::default())
            .unwrap_or_else(|f| panic!("{}", f.rendered))
            .lines,
        vec!["1"]
    );
}

#[test]
fn unreadable_scene_is_an_io_error() {
    let f = Program::load(Path::new("/no/such/scene.stx"), &Options::default())
        .err()
        .unwrap();
    assert_eq!(f.kind, ErrorKind::Io);
    assert!(f.rendered.contains("/no/such/scene.stx"));
}

#[test]
fn params_and_set() {
    let src = "
param fact: real := 1.5 'relief amplitude';
param n: integer := 3 'count';
param on: boolean := false 'switch';
param who: alfa := 'VASE' 'name';
param dir: vector := <<1, 2, 3>> 'direction';
begin writeln(fact, ' ', n, ' ', on, ' ', who, ' ', dir) end.";
    let p = Program::load_source("p.stx", src, &Options::default()).unwrap();
    let params = p.params();
    assert_eq!(params.len(), 5);
    assert_eq!(
        params[0],
        ParamInfo {
            name: "fact".into(),
            ty: "real".into(),
            default: "1.5".into(),
            prompt: "relief amplitude".into(),
            range: None,
        }
    );
    assert_eq!(params[3].default, "'VASE'");
    assert_eq!(params[4].default, "<<1, 2, 3>>");
    assert_eq!(out(src), vec!["1.5 3 false VASE <<1, 2, 3>>"]);
    let sets = |v: &[(&str, &str)]| Options {
        sets: v
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect(),
        ..Options::default()
    };
    let m = run_with(
        src,
        &sets(&[
            ("FACT", "2"),
            ("n", "7"),
            ("on", "true"),
            ("who", "TABLE"),
            ("dir", "0,0,1"),
        ]),
    )
    .unwrap();
    assert_eq!(m.lines, vec!["2 7 true TABLE <<0, 0, 1>>"]);
    let f = run_with(src, &sets(&[("nope", "1")])).err().unwrap();
    assert_eq!(f.kind, ErrorKind::Scene);
    assert!(
        f.rendered.contains("no param `nope`")
            && f.rendered.contains("fact (real)")
            && f.rendered.contains("who (alfa)"),
        "{}",
        f.rendered
    );
    let f = run_with(
        src,
        &sets(&[("n", "2.5"), ("fact", "abc"), ("on", "maybe")]),
    )
    .err()
    .unwrap();
    assert!(
        f.rendered.contains("`2.5` is not an integer"),
        "{}",
        f.rendered
    );
    assert!(
        f.rendered.contains("`abc` is not a number"),
        "{}",
        f.rendered
    );
    assert!(f.rendered.contains("not a boolean"), "{}", f.rendered);
}
