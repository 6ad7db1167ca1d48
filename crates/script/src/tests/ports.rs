//! The report's own programs (SCENE with DEBUT_TEX, ORANGE) ported with only the edits the
//! language asks for, run end to end; and an ignored timing of the interpreted textures.

use super::*;

/// The report's program SCENE (Appendix B) ported with only the edits of SPEC §9, driving the
/// project's port of DEBUT_TEX.
const SCENE_PORT: &str = "
PROGRAM      SCENE( INPUT, OUTPUT , fichier);
uses 'debut_tex.stx';

PROCEDURE    AFFType ( Dithering : INTEGER );           EXTERN;
PROCEDURE    ANTIALIAS ( N : INTEGER );                 EXTERN;
PROCEDURE    Debut_PIE;                                EXTERN;
PROCEDURE    INIT_TEXT2(      F : FIG;
                           XMi, XMax, YMi, YMax, ZMi, ZMax : REAL;
                           FUNCTION Bump( X, Y, Z : REAL): REAL ); EXTERN;
PROCEDURE    INIT_TEXT(      F : FIG;
                           XMi, XMax, YMi, YMax, ZMi, ZMax : REAL); EXTERN;
PROCEDURE    ClearMonitor;                            EXTERN;
PROCEDURE    BckColor( H, L, S : REAL);                EXTERN;
PROCEDURE    Diffuse( I:Vector );                     EXTERN;
FUNCTION     INQMAXVIEWPORT : VECTOR;                 EXTERN;
PROCEDURE    MONITOR( NBLigne : INTEGER );             EXTERN;
TRANSFORM    PutColor ( H, L, S : REAL );              EXTERN;
PROCEDURE    PutNameFig( F : FIG; Nom : ALFA );        EXTERN;
PROCEDURE    PERSCAM( O, I, U: VECTOR; A : REAL);      EXTERN;
PROCEDURE    Point( N:Integer; I:Vector; Dir:Vector ); EXTERN;
PROCEDURE    SetRefl( F : FIG; NoFace : INTEGER;
                     WW, NN : REAL);                      EXTERN;
PROCEDURE    Extrema( F: FIG; VAR XMIN, XMAX, YMIN, YMAX, ZMIN, ZMAX :
                     VECTOR ) ;                         EXTERN;
PROCEDURE    CLOSEFILE(VAR FL : FILINTEGER; VAR ERROR : BOOLEAN );
                         EXTERN;
PROCEDURE    READBINFIG(VAR FL : FILINTEGER; VAR FG : FIG); EXTERN;
PROCEDURE    OPENFILE( VAR F: FILINTEGER; NAM : IDENTFILE;
                         KIND: INTEGER ; VAR ERROR : BOOLEAN) ; EXTERN;
PROCEDURE    SetTexture( V : BOOLEAN );                EXTERN;
PROCEDURE    SetTranspa( V : BOOLEAN );                EXTERN;
PROCEDURE    SetModCoul( V : BOOLEAN );                EXTERN;
PROCEDURE    SetFog( V : BOOLEAN );                  EXTERN;

PARAM Diviseur : INTEGER := 0 '+Diviseur (0/(1..32)?)';
PARAM Anti : INTEGER := 1 '+Antialiasing (1..4) ?';
PARAM RepVase : REAL := 2 '+Nombre de répétition (vase)? ';
PARAM w : REAL := 0.5 '+Coefficient de reflexion (vase)(0..1)? ';
PARAM NN : INTEGER := 30 '+Facteur de highlight (vase)(1..200)? ';
PARAM RepTable : REAL := 1 '+Nombre de repetition pour la table? ';
PARAM RepMur : REAL := 1 '+Nombre de repetition pour le mur? ';
VAR
  Oeil          : Vector;
  Repetition   : REAL;
  Erreur        : BOOLEAN;
F1, F2, F3, F4 : Fig;
XMin, Xmax,
YMin, Ymax,
ZMin, Zmax : Vector;
I : INTEGER;

CONST
  Angle = 28.0;

BEGIN
  BCKColor( 0.0, 0.75, 1.0 );
  Surface( TRUE );
  SetTexture( TRUE );
  SetModCoul( TRUE );
  SetFog( TRUE );
  Monitor( 2 );
  CLEARMONITOR;
  Debut_PIE ;
  CLEARMONITOR;
  AffType( Diviseur );
  WRITELN;
  CLEARMONITOR;
  ANTIALIAS( Anti );
  F1 := cylinder(15, 60, 24);
  F2 := box(<<-80, -10, -50>>, <<80, 0, 50>>);
  F3 := grid(<<-150, -10, 100>>, <<300, 0, 0>>, <<0, 200, 0>>, 4, 4);
  F4 := grid(<<-150, -10, -150>>, <<300, 0, 0>>, <<0, 0, 250>>, 4, 4);
  Repetition := RepVase;
  FOR I := 1 TO NbPolygones(F1) DO
    SetRefl( F1, I, W, nn);
  Extrema( F1, Xmin, Xmax, Ymin, Ymax, Zmin, Zmax );
  IF PROJX(XMax) - PROJX(Xmin) = 0 THEN XMax := <<PROJX(XMin) + 1,
                                         PROJX(XMax), ProjX(XMax)>>;
  IF PROJY(YMax) - PROJY(Ymin) = 0 THEN YMax := <<PROJY(YMin),PROJY(YMax)
                                         + 1, ProjY(YMax)>>;
  IF PROJZ(ZMax) - PROJZ(Zmin) = 0 THEN ZMax :=<<PROJZ(ZMin),PROJZ(ZMax),
                                         ProjZ(ZMax)+1>>;
  PutNameFig( F1, 'VASE' );
  INIT_TEXT( F1, PROJX( XMin )/Repetition, PROJX( XMax )/Repetition,
             PROJY( YMin )/Repetition, PROJY( YMax )/Repetition,
             PROJZ( ZMin )/Repetition, PROJZ( ZMax )/Repetition );
  PutNameFig( F2, 'TABLE' );
  Repetition := RepTable;
  Extrema( F2, Xmin, Xmax, Ymin, Ymax, Zmin, Zmax );
  INIT_TEXT( F2, PROJX( XMin )/Repetition, PROJX( XMax )/Repetition,
             PROJY( YMin )/Repetition, PROJY( YMax )/Repetition,
             PROJZ( ZMin )/Repetition, PROJZ( ZMax )/Repetition );
  PutNameFig( F3, 'MURS' );
  Repetition := RepMur;
  Extrema( F3, Xmin, Xmax, Ymin, Ymax, Zmin, Zmax );
  IF PROJZ(ZMax) - PROJZ(Zmin) = 0 THEN ZMax := <<PROJZ(ZMin),
                                         PROJZ(ZMax), ProjZ(ZMax)+1>>;;
  INIT_TEXT( F3, PROJX( XMin )/Repetition, PROJX( XMax )/Repetition,
             PROJY( YMin )/Repetition, PROJY( YMax )/Repetition,
             PROJZ( ZMin )/Repetition, PROJZ( ZMax )/Repetition );
  PutNameFig( F4, 'PLANCHER' );
  Window( << -70, -70>>, << 70, 70>> );
  Viewport( <<0,0>>, INQMAXVIEWPORT );
  Oeil      := << 0, 60,-250>>;
  Perscam( Oeil, << 0, 0, 0>>, <<0,1,0>>, Angle);
  Point( 1, << 0.6, 0.6, 0.6>>, << 160, -280, 90>>);
  Point( 2, << 0.3, 0.3, 0.3>>, << -90, -90, 10>>);
  Diffuse( << 0.3, 0.3, 0.3 >> );
  DRAW F1, F2, F3, F4;
  image;
  ClearMonitor;
  WRITELN( ' Fini' );
end.";

#[test]
fn the_report_scene_runs_with_debut_tex() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let opts = Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        ..Options::default()
    };
    let p = Program::load_source("scene.stx", SCENE_PORT, &opts)
        .unwrap_or_else(|f| panic!("{}", f.rendered));
    let names: Vec<String> = p.params().iter().map(|p| p.name.to_lowercase()).collect();
    assert!(
        names.contains(&"per_x".to_string()) && names.contains(&"diviseur".to_string()),
        "{names:?}"
    );
    let mut m = Mock::default();
    p.run(&opts, &mut m)
        .unwrap_or_else(|f| panic!("{}", f.rendered));
    assert_eq!(m.lines.last().map(String::as_str), Some(" Fini"));
    let sc = &m.scenes[0];
    assert_eq!(
        sc.figures
            .iter()
            .map(|f| f.name.as_str())
            .collect::<Vec<_>>(),
        ["VASE", "TABLE", "MURS", "PLANCHER"]
    );
    assert!(sc.flags.texture && sc.flags.modcoul && sc.flags.fog);
    assert!(sc.figures[0].refl.iter().all(|r| r.w == 0.5 && r.n == 30.0));
    let tex = m.tex(0).unwrap();
    assert!(tex.has_bump(0) && tex.has_modcoul() && tex.has_fog());
    // The vase's bump is the report's sine grooves: bounded by Fact.
    let pts: Vec<glam::Vec3> = (0..50)
        .map(|i| glam::Vec3::new(i as f32 / 50.0, 0.3, 0.6))
        .collect();
    let mut h = vec![0.0f32; pts.len()];
    tex.bump(0, &pts, &mut h).unwrap();
    assert!(
        h.iter().all(|x| x.abs() <= 0.8 + 1e-5) && h.iter().any(|x| x.abs() > 0.1),
        "{h:?}"
    );
    // The table has no relief; its top (y > 0.99) gets the wood of MODIFCOUL.
    tex.bump(1, &pts, &mut h).unwrap();
    assert!(h.iter().all(|x| *x == 0.0));
    let mut io = [soltex_scene::ModCoulIo {
        old_coord: glam::Vec3::new(0.3, 0.995, 0.4),
        color: glam::Vec3::ONE,
        ..Default::default()
    }];
    tex.modifcoul(1, &mut io).unwrap();
    assert!(io[0].color.x <= 1.0 && io[0].color.x >= 0.0);
    let mut c = [glam::Vec3::ZERO];
    tex.fog(
        glam::Vec3::new(0.0, 60.0, -250.0),
        &[glam::Vec3::new(0.0, 0.0, 0.0)],
        &mut c,
    )
    .unwrap();
    assert!((c[0].x - 0.67).abs() < 1e-5, "{}", c[0]);
}

/// The report's ORANGE (Appendix ): its extern lines, `INIT_TEXT2` with a local
/// height function, window/viewport and INQMAXVIEWPORT.
const ORANGE_PORT: &str = "
PROGRAM      ORANGE( INPUT, OUTPUT , fichier);
PROCEDURE      AFFType ( Dithering : INTEGER );                      EXTERN;
PROCEDURE      ANTIALIAS ( N : INTEGER );                            EXTERN;
PROCEDURE      INIT_TEXT2(          F : FIG;
                                   XMi, XMax, YMi, YMax, ZMi, ZMax : REAL;
                                   FUNCTION Bump( X, Y, Z : REAL ): REAL ); EXTERN;
PROCEDURE      ClearMonitor;                                         EXTERN;
PROCEDURE      BckColor( H, L, S : REAL);                           EXTERN;
PROCEDURE      Diffuse( I:Vector );                                    EXTERN;
FUNCTION       INQMAXVIEWPORT : VECTOR;                             EXTERN;
PROCEDURE      MONITOR( NBLigne : INTEGER );                         EXTERN;
PROCEDURE      PERSCAM( O, I, U: VECTOR; A : REAL);               EXTERN;
PROCEDURE      Point( N:Integer; I:Vector; Dir:Vector );          EXTERN;
PROCEDURE      Extrema( F: FIG; VAR XMIN, XMAX, YMIN, YMAX,
                        ZMIN, ZMAX : VECTOR ) ;                     EXTERN;
PROCEDURE      CLOSEFILE(VAR FL : FILINTEGER; VAR ERROR : BOOLEAN ); EXTERN;
PROCEDURE      READBINFOG(VAR FL : FILINTEGER; VAR FG : FIG);      EXTERN;
PROCEDURE      OPENFILE( VAR F: FILINTEGER; NAM : IDENTFILE;
                        KIND: INTEGER ; VAR ERROR : BOOLEAN) ; EXTERN;
PROCEDURE      SetTexture( V : BOOLEAN );                           EXTERN;
PROCEDURE      SetModCoul( V : BOOLEAN );                          EXTERN;
PARAM Anti : INTEGER := 2 'antialiasing';
VAR
  Ran           : INTEGER;
  Oeil          : Vector;
  F1            : FIG;
  XMin, Xmax, YMin, Ymax,
  ZMin, Zmax   : Vector;
  Erreur         : BOOLEAN;
CONST
  PI  =  3.1415926;
  PI2 =  6.2831852;
  Angle        =  28.0;
FUNCTION Bump( X, Y, Z : REAL ): REAL;
BEGIN
  Bump := 0.3 * (Hasard(X, Y, Z, 4) - 0.5) + 0.1 * COS(PI2 * 8 * X);
END;
BEGIN
F1 := sphere(40, 48, 24);
PutColor(F1, 150, 0.5, 0.9);
Extrema( F1, XMin, XMax, YMin, YMax, ZMin, ZMax );
ANTIALIAS( Anti );
BCKColor( 0.0, 0.75, 1.0 );
Surface( TRUE );
SetTexture( TRUE );
SetModCoul( FALSE );
INIT_TEXT2( F1, PROJX( XMin )/4, PROJX( XMax )/4,
            PROJY( YMin )/4, PROJY( YMax )/4,
            PROJZ( ZMin )/4, PROJZ( ZMax )/4,
            Bump );
Window( << -45, -45>>, << 45, 45>> );
Viewport( <<0,0>>, INQMAXVIEWPORT );
Oeil      := << 0, 180,-300>>;
Perscam( Oeil, << 0, 0, 0>>, <<0,1,0>>, Angle);
Point( 1, << 0.6, 0.6, 0.6>>, << 160, -320, 90>>);
Diffuse( << 0.5, 0.6, 0.6 >> );
DRAW F1;
image;
ClearMonitor;
WRITELN( ' Fini ' );
end.";

#[test]
fn the_report_orange_runs() {
    let m = run(ORANGE_PORT);
    let sc = &m.scenes[0];
    let f = &sc.figures[0];
    let ts = f.texture.as_ref().unwrap();
    assert_eq!(m.bump_name(0, 0).as_deref(), Some("Bump"));
    assert_eq!(ts.table_size, Some(64));
    assert!((ts.extent.x - 20.0).abs() < 0.1, "{}", ts.extent);
    assert_eq!(sc.settings.antialias, 2);
    assert_eq!(
        sc.camera.viewport,
        Some((glam::Vec2::ZERO, glam::Vec2::ONE))
    );
    assert_eq!(m.lines, vec![" Fini "]);
    let tex = m.tex(0).unwrap();
    let mut h = [0.0f32];
    tex.bump(0, &[glam::Vec3::new(0.0, 0.0, 0.0)], &mut h)
        .unwrap();
    assert!(h[0].abs() <= 0.25, "{}", h[0]);
}

#[test]
#[ignore]
fn bench_interpreted_bump() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let opts = Options {
        shaders_dir: Some(root.join("shaders-cpu")),
        ..Options::default()
    };
    let p = Program::load_source("scene.stx", SCENE_PORT, &opts).unwrap();
    let mut m = Mock::default();
    p.run(&opts, &mut m).unwrap();
    let tex = m.tex(0).unwrap();
    let pts: Vec<glam::Vec3> = (0..100_000)
        .map(|i| glam::Vec3::new((i % 317) as f32 / 317.0, (i % 101) as f32 / 101.0, 0.3))
        .collect();
    let mut h = vec![0.0f32; pts.len()];
    let t = std::time::Instant::now();
    tex.bump(0, &pts, &mut h).unwrap();
    println!(
        "bump: {:.0} ns/point",
        t.elapsed().as_nanos() as f64 / pts.len() as f64
    );
    let mut io: Vec<ModCoulIo> = pts
        .iter()
        .map(|p| ModCoulIo {
            old_coord: *p + glam::Vec3::Y,
            color: glam::Vec3::ONE,
            ..Default::default()
        })
        .collect();
    let t = std::time::Instant::now();
    tex.modifcoul(1, &mut io).unwrap();
    println!(
        "modifcoul (table wood): {:.0} ns/point",
        t.elapsed().as_nanos() as f64 / pts.len() as f64
    );
}
