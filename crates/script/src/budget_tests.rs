//! Tests of the script's share of the resource budget: calls counted as iterations, memory
//! charged for variables, frames, `write` text, figures, copies and merges (and all given
//! back), the frame bound, the deadline, and the f64 handling of directions and distances.

use crate::*;
use glam::Vec3;
use soltex_scene::TextureFns;
use std::time::Duration;

fn opts_with(budget: Budget) -> Options {
    Options {
        budget: Arc::new(budget),
        ..Options::default()
    }
}

fn run_opts(src: &str, opts: &Options) -> Result<Collect, Failure> {
    let p = Program::load_source("test.stx", src, opts)?;
    let mut host = Collect::new(usize::MAX);
    p.run(opts, &mut host)?;
    Ok(host)
}

fn failure(src: &str, opts: &Options) -> Failure {
    match run_opts(src, opts) {
        Ok(_) => panic!("expected a failure"),
        Err(f) => f,
    }
}

const EXPONENTIAL: &str = "function f(n: integer): integer;\nbegin\n  if n = 0 then f := 1 else f := f(n - 1) + f(n - 1)\nend;\nbegin\n  writeln(f(60))\nend.";

#[test]
fn calls_count_as_iterations() {
    let opts = Options {
        script_iteration_limit: 1000,
        ..Options::default()
    };
    // A call costs SCRIPT_CALL_COST = 8: 1 + 2 + … + 64 = 127 calls for f(6), 1016, past
    // 1000; f(5) makes 63 calls, 504.
    assert_eq!(crate::interp::SCRIPT_CALL_COST, 8);
    let ok = EXPONENTIAL.replace("f(60)", "f(5)");
    assert!(run_opts(&ok, &opts).is_ok());
    let f = failure(&EXPONENTIAL.replace("f(60)", "f(6)"), &opts);
    assert_eq!(f.kind, ErrorKind::Scene);
    assert!(
        f.rendered.starts_with("test.stx:3:")
            && f.rendered
                .contains("limit of 1000 loop iterations and calls"),
        "{}",
        f.rendered
    );
}

/// f(60) without a loop ends at the limit (10^6 here; the corpus's case 409 runs the default
/// 10^8 through the binary).
#[test]
fn exponential_recursion_stops_within_seconds() {
    let opts = Options {
        script_iteration_limit: 1_000_000,
        ..Options::default()
    };
    let t0 = std::time::Instant::now();
    let f = failure(EXPONENTIAL, &opts);
    assert!(
        f.rendered
            .contains("limit of 1000000 loop iterations and calls"),
        "{}",
        f.rendered
    );
    assert!(t0.elapsed() < Duration::from_secs(20), "{:?}", t0.elapsed());
}

#[test]
fn exponential_recursion_in_a_bump_stops_per_fragment() {
    let src = "function g(n: integer): real;\nbegin\n  if n = 0 then g := 0 else g := g(n - 1) + g(n - 1)\nend;\nfunction bump(x, y, z: real): real;\nbegin\n  bump := g(60)\nend;\nvar f: fig;\nbegin\n  f := sphere(10, 8, 4); draw f; image\nend.";
    let host = run_opts(src, &Options::default()).unwrap();
    let t = host.interpreted(0, &Options::default().budget).unwrap();
    let mut out = [0.0f32; 2];
    let t0 = std::time::Instant::now();
    let e = t.bump(0, &[Vec3::ZERO, Vec3::ONE], &mut out).unwrap_err();
    assert!(
        e.message()
            .contains("limit of 10000 loop iterations and calls"),
        "{e}"
    );
    assert!(t0.elapsed() < Duration::from_secs(10));
}

#[test]
fn arrays_are_charged_before_they_exist() {
    // A global of 2^40 elements: refused at its declaration, nothing allocated.
    let opts = opts_with(Budget::new(64 << 20));
    let f = failure(
        "var a: array[1..1048576] of array[1..1048576] of real;\nbegin image end.",
        &opts,
    );
    assert!(
        f.rendered
            .starts_with("test.stx:1:5: error: out of memory: the variable `a` needs"),
        "{}",
        f.rendered
    );
    assert_eq!(opts.budget.peak(), 0);
    // A local array per call of a recursion: the budget runs out at the call, long before the
    // recursion limit, and everything is given back afterwards.
    let src = "procedure p(n: integer);\nvar a: array[1..100000] of real;\nbegin\n  a[1] := n;\n  if n > 0 then p(n - 1)\nend;\nbegin p(1000) end.";
    let f = failure(src, &opts);
    assert!(
        f.rendered
            .contains("this call of `p` (its local variables) needs"),
        "{}",
        f.rendered
    );
    assert_eq!(opts.budget.used(), 0);
    let frame = interp::type_bytes(&types::Type::Array(std::sync::Arc::new(types::ArrayType {
        lo: 1,
        hi: 100_000,
        elem: types::Type::Real,
    })));
    assert!(
        opts.budget.peak() > (64 << 20) - frame,
        "{}",
        opts.budget.peak()
    );
}

#[test]
fn text_waiting_for_writeln_is_charged() {
    let opts = opts_with(Budget::new(1 << 20));
    let src = "var a: array[1..1000] of real; i: integer;\nbegin\n  for i := 1 to 100000 do\n    write(a)\nend.";
    let f = failure(src, &opts);
    assert!(
        f.rendered
            .contains("test.stx:4:5: error: out of memory: the text written so far"),
        "{}",
        f.rendered
    );
    assert_eq!(opts.budget.used(), 0);
    // A `writeln` gives the line's bytes back: the same volume in lines runs.
    let lines = src.replace("write(a)", "writeln(a)");
    assert!(run_opts(&lines, &opts).is_ok());
}

#[test]
fn figures_copies_and_merges_are_charged() {
    let opts = opts_with(Budget::new(32 << 20));
    let one = world::mesh_bytes(&soltex_mesh::r#gen::sphere(10.0, 200, 100).unwrap());
    let f = failure(
        "var f, g: fig; i: integer;\nbegin\n  f := sphere(10, 200, 100);\n  for i := 1 to 1000 do\n    g := copy(f)\nend.",
        &opts,
    );
    assert!(
        f.rendered
            .contains("test.stx:5:10: error: out of memory: this copy needs"),
        "{}",
        f.rendered
    );
    assert!(opts.budget.peak() + one > 32 << 20);
    assert_eq!(
        opts.budget.used(),
        0,
        "figures are given back when the run ends"
    );
    let f = failure(
        "var f, g: fig; i: integer;\nbegin\n  f := sphere(10, 200, 100);\n  for i := 1 to 1000 do\n    g := merge(f, f)\nend.",
        &opts,
    );
    assert!(
        f.rendered.contains("out of memory: this merge needs"),
        "{}",
        f.rendered
    );
    // merge keeps the generators' triangle limit.
    let f = failure(
        "var f, g: fig;\nbegin\n  f := sphere(10, 1000, 1000);\n  g := merge(f, f, f)\nend.",
        &Options::default(),
    );
    assert!(
        f.rendered
            .contains("merge would have 5994000 triangles, more than the limit"),
        "{}",
        f.rendered
    );
    // A generator is refused from its counts, before its mesh is made.
    let f = failure("var f: fig;\nbegin f := sphere(10, 1400, 1400) end.", &opts);
    assert!(
        f.rendered.contains("out of memory: this sphere needs"),
        "{}",
        f.rendered
    );
}

#[test]
fn frames_are_bounded() {
    let opts = Options {
        max_frames: 5,
        ..Options::default()
    };
    let src = "var i: integer;\nbegin\n  for i := 1 to 5 do image\nend.";
    assert_eq!(run_opts(src, &opts).unwrap().scenes.len(), 5);
    let f = failure(&src.replace("to 5", "to 6"), &opts);
    assert!(
        f.rendered.contains("test.stx:3:22: error: this would be image number 6, but a run may make at most 5 (--max-frames)"),
        "{}",
        f.rendered
    );
}

#[test]
fn the_deadline_ends_an_endless_loop_as_a_render_error() {
    let opts = opts_with(Budget::unlimited().with_timeout(Some(Duration::from_millis(200))));
    let t0 = std::time::Instant::now();
    let f = failure(
        "var x: integer;\nbegin\n  while true do x := (x + 1) mod 7\nend.",
        &opts,
    );
    assert_eq!(f.kind, ErrorKind::Render);
    assert!(
        f.rendered
            .starts_with("test.stx:3:3: error: the time limit of 0.2 s (--timeout) was passed"),
        "{}",
        f.rendered
    );
    assert!(t0.elapsed() < Duration::from_secs(20));
}

#[test]
fn directions_are_normalised_in_f64() {
    let n = |v: glam::DVec3| world::unit_f64(v).unwrap();
    assert_eq!(n(glam::DVec3::new(1e30, 0.0, 0.0)), Vec3::X);
    assert_eq!(n(glam::DVec3::new(0.0, 1e300, 0.0)), Vec3::Y);
    assert_eq!(n(glam::DVec3::new(0.0, 0.0, -1e-300)), -Vec3::Z);
    assert!(world::unit_f64(glam::DVec3::ZERO).is_none());
    // Ordinary vectors are left as they are (their bits unchanged).
    assert_eq!(
        world::direction(glam::DVec3::new(160.0, -320.0, 90.0)),
        Some(Vec3::new(160.0, -320.0, 90.0))
    );
    let src = "var f, g: fig; a, b, c, d, e, h, a2, b2, c2, d2, e2, h2: vector;\nbegin\n  f := box(<<0,0,0>>, <<1,2,3>>); g := box(<<0,0,0>>, <<1,2,3>>);\n  rotate(f, <<0,0,0>>, 90, <<1e30, 0, 0>>); rotate(g, <<0,0,0>>, 90, <<1, 0, 0>>);\n  extrema(f, a, b, c, d, e, h); extrema(g, a2, b2, c2, d2, e2, h2);\n  if (a <> a2) or (b <> b2) or (c <> c2) or (d <> d2) or (e <> e2) or (h <> h2) then writeln(1 div 0)\nend.";
    run_opts(src, &Options::default()).unwrap();
    // A light whose f32 square underflows is still a direction, and an up vector whose
    // square overflows still an up vector.
    let src = "var f: fig;\nbegin\n  f := sphere(10, 8, 4);\n  point(1, <<1,1,1>>, <<1e-30, -1e-30, 0>>);\n  perscam(<<0,0,-60>>, <<0,0,0>>, <<0,1e30,0>>, 28);\n  draw f; image\nend.";
    let host = run_opts(src, &Options::default()).unwrap();
    let s = &host.scenes[0];
    assert!((s.lights[0].direction - Vec3::new(1.0, -1.0, 0.0).normalize()).length() < 1e-6);
    assert_eq!(s.camera.up, Vec3::Y);
    // Distances that overflow say so.
    let f = failure(
        "begin perscam(<<0,0,1e38>>, <<0,0,0>>, <<0,1,0>>, 28) end.",
        &Options::default(),
    );
    assert!(
        f.rendered
            .contains("the eye is 1e38 from the interest point, too far"),
        "{}",
        f.rendered
    );
    let f = failure(
        "var f: fig;\nbegin f := sphere(1, 8, 4); scale(f, 1e40) end.",
        &Options::default(),
    );
    assert!(
        f.rendered
            .contains("the scale factor 1e40 is beyond the range"),
        "{}",
        f.rendered
    );
}
