//! Texture functions: `extern` lines, the purity rule and signatures as checked, and the
//! interpreted BUMP, MODIFCOUL and FOG (faults, threads, recursion).

use super::*;

#[test]
fn extern_lines() {
    // The report's lines for built-ins, including a transform and unused file I/O.
    let ok = "
PROCEDURE AFFType ( Dithering : INTEGER ); EXTERN;
TRANSFORM PutColor ( H, L, S : REAL ); EXTERN;
FUNCTION INQMAXVIEWPORT : VECTOR; EXTERN;
PROCEDURE Extrema( F: FIG; VAR XMIN, XMAX, YMIN, YMAX, ZMIN, ZMAX : VECTOR ); EXTERN;
PROCEDURE CLOSEFILE(VAR FL : FILINTEGER; VAR ERROR : BOOLEAN ); EXTERN;
PROCEDURE READBINFOG(VAR FL : FILINTEGER; VAR FG : FIG); EXTERN;
PROCEDURE OPENFILE( VAR F: FILINTEGER; NAM : IDENTFILE; KIND: INTEGER ; VAR ERROR : BOOLEAN) ; EXTERN;
PROCEDURE ClearMonitor; EXTERN;
PROCEDURE MONITOR( NBLigne : INTEGER ); EXTERN;
Function Hasard( X, Y, Z : REAL; Repetition : INTEGER ):Real; Extern;
PROCEDURE Debut; EXTERN;
procedure debut; begin writeln('debut') end;
begin Monitor(2); ClearMonitor; Debut end.";
    assert_eq!(out(ok), vec!["debut"]);
    let e = err(
        "PROCEDURE PERSCAM( O, I: VECTOR; A : REAL); EXTERN;\nTRANSFORM PutColor ( F: FIG; H, L, S : REAL ); EXTERN;\nprocedure nowhere(x: real); extern;\nprocedure p(a: real); begin end;\nprocedure p2(a, b: real); extern;\nbegin end.",
    );
    assert!(
        e.contains("test.stx:1:") && e.contains("PERSCAM") && e.contains("3 parameter"),
        "{e}"
    );
    assert!(e.contains("test.stx:2:") && e.contains("PutColor"), "{e}");
    assert!(
        e.contains("test.stx:3:") && e.contains("names no built-in"),
        "{e}"
    );
    assert!(e.contains("test.stx:5:") && e.contains("p2"), "{e}");
    let e = err(
        "PROCEDURE OPENFILE(A, B, C, D: integer); EXTERN;\nvar a: integer;\nbegin openfile(a, a, a, a) end.",
    );
    assert!(
        e.contains("test.stx:3:") && e.contains("extern lines only"),
        "{e}"
    );
}

#[test]
fn texture_functions_may_not_assign_globals_or_build_the_scene() {
    let e = err("
var g: real; h: fig;
function helper(x: real): real; begin g := x; helper := x end;
function deeper(x: real): real; begin deeper := helper(x) end;
function bump(x, y, z: real): real; begin bump := deeper(x) end;
procedure fog(point, oeil: vector; var cc: color); begin h := sphere(1, 4, 4) end;
function table(x, y, z: real): real; begin translate(h, <<1,0,0>>); table := 0 end;
procedure setup; begin g := 1 end;
begin setup; h := cube(1); init_text2(h, 0, 1, 0, 1, 0, 1, table); end.");
    assert!(
        e.contains("test.stx:3:") && e.contains("may not assign the global `g`"),
        "{e}"
    );
    assert!(e.contains("BUMP: bump → deeper → helper"), "{e}");
    assert!(e.contains("test.stx:6:") && e.contains("sphere"), "{e}");
    assert!(
        e.contains("test.stx:7:") && e.contains("translate") && e.contains("init_text2"),
        "{e}"
    );
    assert!(
        !e.contains("test.stx:8:"),
        "setup is not reachable from a texture function: {e}"
    );
    // Passing a global as a var argument is an assignment too.
    let e = err(
        "var g: real;\nprocedure set(var r: real); begin r := 1 end;\nfunction bump(x, y, z: real): real; begin set(g); bump := 0 end;\nbegin end.",
    );
    assert!(e.contains("test.stx:3:") && e.contains("`g`"), "{e}");
}

#[test]
fn texture_signatures_are_checked() {
    let e = err(
        "function bump(x, y: real): real; begin end;\nprocedure modifcoul(a: vector); begin end;\nfunction fog(p, o: vector): real; begin end;\nbegin end.",
    );
    assert!(
        e.contains("test.stx:1:") && e.contains("BUMP does not have the signature"),
        "{e}"
    );
    assert!(e.contains("test.stx:2:") && e.contains("MODIFCOUL"), "{e}");
    assert!(e.contains("test.stx:3:") && e.contains("FOG"), "{e}");
    // The report's forms are accepted: BUMP with a (var) name, MODIFCOUL, FOG.
    let ok = "
function Bump(x, y, z: real; var Nom: alfa): real; begin Bump := 0 end;
PROCEDURE ModifCoul( OldCoord, Coord, Normale : VECTOR; FUNCTION Hauteur( X, Y, Z : REAL ):REAL;
  VAR NOM : ALFA; VAR Couleur : RECCOUL ; VAR TMin, Tmax, M : REAL ; VAR Trans : BOOLEAN); begin end;
PROCEDURE FOG( Point, Oeil : VECTOR; VAR CC : COLOR ); begin end;
begin end.";
    run(ok);
}

/// The report's MCUBE (Appendix) with the die's figure: below -0.01 white, else red
/// and transparent.
const MCUBE: &str = "
var g: real;
function bump(x, y, z: real): real;
begin if x < 0.5 then bump := -g else bump := g end;
PROCEDURE       ModifCoul( OldCoord, Coord, Normale : VECTOR;
                           FUNCTION Hauteur( X, Y, Z : REAL ):REAL;
                           VAR NOM : ALFA; VAR Couleur : RECCOUL ;
                           VAR TMin, Tmax, M : REAL ; VAR Trans : BOOLEAN);
VAR
  B : REAL;
BEGIN
  B := Hauteur( PROJX( OldCoord ), PROJY( OldCoord ), PROJZ( OldCoord ) );

  if B < -0.01 then With Couleur.Coul DO BEGIN
    G := 0.9;
    R := 0.9;
    B := 0.9;
  END
  ELSE BEGIN
    TMin := 0.3 ;
    Tmax := 0.7 ;
    M := 0.6 ;
    WITH Couleur.Coul DO BEGIN
      R := 1;
      G := 0;
      B := 0;
    END;
    TRANS := TRUE;
  END;
END;
var de: fig;
begin
  g := 0.5;
  de := cube(10); putnamefig(de, 'DE');
  init_text(de, -5, 5, -5, 5, -5, 5);
  draw de; image;
  g := 1;
  image;
end.";

#[test]
fn interpreted_modifcoul_mcube() {
    let m = run(MCUBE);
    let tex = m.tex(0).expect("texture functions");
    assert!(tex.has_modcoul() && tex.has_bump(0) && !tex.has_fog());
    let base = ModCoulIo {
        color: glam::Vec3::splat(0.2),
        w: 0.1,
        n: 5.0,
        tmin: 0.0,
        tmax: 0.0,
        m: 1.0,
        trans: false,
        ..Default::default()
    };
    let mut io = [
        ModCoulIo {
            old_coord: glam::Vec3::new(0.2, 0.5, 0.5),
            ..base
        },
        ModCoulIo {
            old_coord: glam::Vec3::new(0.8, 0.5, 0.5),
            ..base
        },
    ];
    tex.modifcoul(0, &mut io).unwrap();
    assert_eq!(io[0].color, glam::Vec3::splat(0.9));
    assert!(!io[0].trans && io[0].tmin == 0.0);
    assert_eq!(io[1].color, glam::Vec3::new(1.0, 0.0, 0.0));
    assert!(io[1].trans && io[1].tmin == 0.3 && io[1].tmax == 0.7 && io[1].m == 0.6);
    assert_eq!((io[1].w, io[1].n), (0.1, 5.0));
    // Globals are frozen per image: the first image sees g = 0.5, the second g = 1.
    let mut h = [0.0f32; 2];
    tex.bump(
        0,
        &[
            glam::Vec3::new(0.2, 0.0, 0.0),
            glam::Vec3::new(0.9, 0.0, 0.0),
        ],
        &mut h,
    )
    .unwrap();
    assert_eq!(h, [-0.5, 0.5]);
    let tex2 = m.tex(1).unwrap();
    tex2.bump(0, &[glam::Vec3::new(0.9, 0.0, 0.0)], &mut h[..1])
        .unwrap();
    assert_eq!(h[0], 1.0);
}

#[test]
fn interpreted_bump_with_name_and_table_functions() {
    let src = "
function Bump(x, y, z: real; var Nom: alfa): real;
begin
  IF Nom = 'VASE' THEN Bump := x + y + z
  ELSE IF Nom = 'TABLE' THEN;
end;
function orange(x, y, z: real): real; begin orange := 10 * x end;
var a, b, c: fig;
begin
  a := cube(1); putnamefig(a, 'VASE'); b := cube(1); putnamefig(b, 'TABLE');
  c := sphere(1, 8, 4); init_text2(c, 0, 1, 0, 1, 0, 1, orange, 16);
  draw a, b, c; image;
end.";
    let m = run(src);
    let sc = &m.scenes[0];
    let ts = sc.figures[2].texture.as_ref().unwrap();
    assert_eq!(m.bump_name(0, 2).as_deref(), Some("orange"));
    assert_eq!(ts.table_size, Some(16));
    let tex = m.tex(0).unwrap();
    let t = [glam::Vec3::new(0.25, 0.5, 0.125)];
    let mut h = [9.0f32];
    tex.bump(0, &t, &mut h).unwrap();
    assert_eq!(h[0], 0.875);
    tex.bump(1, &t, &mut h).unwrap();
    assert_eq!(h[0], 0.0, "a branch that assigns nothing returns 0");
    tex.bump(2, &t, &mut h).unwrap();
    assert_eq!(h[0], 2.5);
}

#[test]
fn interpreted_fog_and_faults() {
    let src = "
var k: real;
PROCEDURE FOG( Point, Oeil : VECTOR; VAR CC : COLOR );
VAR X, Y, Z, TT : REAL;
BEGIN
  Y := PROJY( Point );
  IF Y < 10.0 THEN BEGIN
    TT := Y / 15.0 + 0.33;
    CC.R := 1-TT + TT * CC.R;
    CC.G := 1-TT + TT * CC.G;
    CC.B := 1-TT + TT * CC.B;
  END;
END;
function bump(x, y, z: real): real;
var i: integer;
begin
  if x > 0.5 then bump := 1 / (x - x)
  else if y > 0.5 then while true do i := i + 1
  else bump := sqrt(y - 1)
end;
var f: fig;
begin f := cube(1); draw f; image end.";
    let m = run(src);
    let tex = m.tex(0).unwrap();
    assert!(tex.has_fog());
    let mut c = [
        glam::Vec3::new(0.0, 0.5, 1.0),
        glam::Vec3::new(0.0, 0.5, 1.0),
    ];
    tex.fog(
        glam::Vec3::ZERO,
        &[
            glam::Vec3::new(0.0, 0.0, 0.0),
            glam::Vec3::new(0.0, 20.0, 0.0),
        ],
        &mut c,
    )
    .unwrap();
    assert!(
        (c[0] - glam::Vec3::new(0.67, 0.835, 1.0))
            .abs()
            .max_element()
            < 1e-5,
        "{}",
        c[0]
    );
    assert_eq!(c[1], glam::Vec3::new(0.0, 0.5, 1.0));
    let mut h = [0.0f32];
    let e = tex
        .bump(0, &[glam::Vec3::new(0.9, 0.0, 0.0)], &mut h)
        .unwrap_err();
    let shown = m.shown(&e);
    assert!(
        shown.contains("test.stx:17:") && shown.contains("division by zero"),
        "{shown}"
    );
    let e = tex
        .bump(0, &[glam::Vec3::new(0.1, 0.9, 0.0)], &mut h)
        .unwrap_err();
    assert!(e.message().contains("loop limit of 10000"), "{e}");
    let e = tex
        .bump(0, &[glam::Vec3::new(0.1, 0.1, 0.0)], &mut h)
        .unwrap_err();
    assert!(e.message().contains("sqrt"), "{e}");
}

#[test]
fn textures_are_send_sync_and_agree_across_threads() {
    fn assert_send_sync<T: Send + Sync>() {}
    assert_send_sync::<textures::InterpretedTextures>();
    let m = run(MCUBE);
    let tex = m.tex(0).unwrap();
    let pts: Vec<glam::Vec3> = (0..1000)
        .map(|i| glam::Vec3::new(i as f32 / 1000.0, 0.3, 0.7))
        .collect();
    let mut serial = vec![0.0f32; pts.len()];
    tex.bump(0, &pts, &mut serial).unwrap();
    std::thread::scope(|s| {
        for _ in 0..4 {
            let tex = tex.clone();
            let pts = &pts;
            let serial = &serial;
            s.spawn(move || {
                let mut out = vec![0.0f32; pts.len()];
                tex.bump(0, pts, &mut out).unwrap();
                assert_eq!(&out, serial);
            });
        }
    });
}

#[test]
fn texture_recursion_is_bounded_and_fits_a_small_stack() {
    let src = "
var depth: integer;
function r(n: integer): real;
var a, b: vector; c: reccoul;
begin if n <= 0 then r := 0 else r := 1 + r(n - 1) * 1 end;
function bump(x, y, z: real): real; begin bump := r(depth) end;
var f: fig;
begin f := cube(1); depth := 60; draw f; image; depth := 1000; image end.";
    let m = run(src);
    let ok = m.tex(0).unwrap();
    let deep = m.tex(1).unwrap();
    // 60 nested interpreted calls on a 256 KiB native stack (rayon's threads have 2 MiB).
    let h = std::thread::Builder::new()
        .stack_size(256 * 1024)
        .spawn(move || {
            let mut h = [0.0f32];
            ok.bump(0, &[glam::Vec3::ZERO], &mut h).map(|_| h[0])
        })
        .unwrap()
        .join()
        .unwrap();
    assert_eq!(h, Ok(60.0));
    let mut h = [0.0f32];
    let e = deep.bump(0, &[glam::Vec3::ZERO], &mut h).unwrap_err();
    assert!(e.message().contains("recursion limit of 64"), "{e}");
}

#[test]
fn with_on_a_global_inside_a_texture_function_is_rejected() {
    let e = err(
        "var gc: color;\nprocedure fog(p, o: vector; var cc: color);\nbegin with gc do r := 1 end;\nbegin end.",
    );
    assert!(e.contains("test.stx:3:18") && e.contains("`gc`"), "{e}");
}

#[test]
fn the_program_lists_what_texture_functions_reach() {
    let src = "
function leaf(x: real): real; begin leaf := x end;
function mid(x: real): real; begin mid := leaf(x) end;
function bump(x, y, z: real): real; begin bump := mid(x) end;
function table(x, y, z: real): real; begin table := 0 end;
procedure unrelated; begin end;
var f: fig;
begin unrelated; f := cube(1); init_text2(f, 0, 1, 0, 1, 0, 1, table) end.";
    let p = Program::load_source("t.stx", src, &Options::default()).unwrap();
    let hir = p.hir();
    let names: Vec<&str> = hir
        .texture_routines
        .iter()
        .map(|&r| hir.routines[r as usize].name.as_str())
        .collect();
    assert_eq!(names, ["leaf", "mid", "bump", "table"]);
    assert_eq!(
        hir.bump.map(|r| hir.routines[r as usize].key.as_str()),
        Some("bump")
    );
}

#[test]
fn soup_header_checks() {
    let text = format!(
        "{}\nbegin x := 0.2; f := cube(1); draw f; image end.",
        super::no_panic::HEADER
    );
    let m = run(&text);
    let t = m.tex(0).unwrap();
    let mut h = [0.0f32];
    assert!(t.bump(0, &[glam::Vec3::splat(0.5)], &mut h).is_ok());
}
