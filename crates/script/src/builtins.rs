//! THE table of built-ins (SPEC §4): every built-in name, its signature(s), its kind and its
//! implementation id. The checker resolves calls against it, the interpreter dispatches on
//! [`B`], and the texture compiler (crate shade) reads the same ids. Nothing else in soltex
//! lists built-ins. Knows nothing about how each one is computed.

use crate::types::{Mode, RoutineSig, Type};

/// Implementation id of a built-in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum B {
    // Math.
    Abs,
    Sqr,
    Sqrt,
    Sin,
    Cos,
    Tan,
    Arctan,
    Atan2,
    Exp,
    Ln,
    Log10,
    Pow,
    Floor,
    Ceil,
    Trunc,
    Round,
    Frac,
    Min,
    Max,
    Clamp,
    Mix,
    Smoothstep,
    // Vectors.
    ProjX,
    ProjY,
    ProjZ,
    Dot,
    Cross,
    Norm,
    Normalize,
    Vec,
    // Random.
    Random,
    Randomize,
    // Noise.
    Hasard,
    Noise,
    Fbm,
    Turbulence,
    // Figures.
    Sphere,
    Cube,
    Box,
    Cylinder,
    Cone,
    Torus,
    Lathe,
    Grid,
    Load,
    Merge,
    Copy,
    Translate,
    Rotate,
    Scale,
    PutColor,
    PutRgb,
    SetRefl,
    SetTransp,
    PutNameFig,
    Extrema,
    NbPolygones,
    // View and lights.
    PersCam,
    ParCam,
    Window,
    Viewport,
    InqMaxViewport,
    Point,
    Diffuse,
    BckColor,
    // Image.
    Resolution,
    Antialias,
    AffType,
    Surface,
    // Texture.
    SetTexture,
    SetModCoul,
    SetTransparency,
    SetFog,
    InitText,
    InitText2,
    BumpFootprint,
    // Drawing.
    Image,
    Clear,
    // Output.
    Writeln,
    Write,
    // Accepted, do nothing.
    ClearMonitor,
    Monitor,
    // Accepted in `extern` lines only (the report's file I/O, replaced by `load`).
    OpenFile,
    CloseFile,
    ReadBinFig,
}

/// What a built-in may touch; decides where it may be called.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// A function of its arguments only: allowed everywhere, including constant expressions
    /// and texture functions.
    Pure,
    /// Reads or changes the random generator's state: script only.
    Random,
    /// Builds or reads the scene: script only (never inside a texture function).
    Scene,
    /// Prints to the host: script only.
    Output,
    /// Accepted and ignored (`clearmonitor`, `monitor(n)`, SPEC §4).
    NoOp,
    /// Known so that the report's `EXTERN` lines are accepted; calling it is an error.
    ExternOnly,
}

/// A parameter type in the table: a checked type, or one of a few families.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum P {
    Int,
    Real,
    Bool,
    Str,
    Vector,
    Fig,
    /// Any `array[..] of vector` (the `lathe` profile).
    VecArray,
    /// `function(x, y, z: real): real` (an `init_text2` height function).
    Fn3,
    /// Anything printable (`writeln`) or anything at all (extern-only names).
    Any,
    /// `var` vector (the `extrema` outputs).
    VarVector,
}

impl P {
    /// The checked type this parameter stands for, when it is a single one.
    pub fn ty(self) -> Option<Type> {
        Some(match self {
            P::Int => Type::Int,
            P::Real => Type::Real,
            P::Bool => Type::Bool,
            P::Str => Type::Str,
            P::Vector | P::VarVector => Type::Vector,
            P::Fig => Type::Fig,
            P::Fn3 => Type::Routine(std::sync::Arc::new(fn3_sig())),
            P::VecArray | P::Any => return None,
        })
    }

    pub fn mode(self) -> Mode {
        if self == P::VarVector {
            Mode::Var
        } else {
            Mode::Value
        }
    }

    pub fn describe(self) -> &'static str {
        match self {
            P::Int => "integer",
            P::Real => "real",
            P::Bool => "boolean",
            P::Str => "alfa",
            P::Vector => "vector",
            P::VarVector => "var vector",
            P::Fig => "fig",
            P::VecArray => "array of vector",
            P::Fn3 => "function(real, real, real): real",
            P::Any => "any value",
        }
    }
}

/// `function(x, y, z: real): real`.
pub fn fn3_sig() -> RoutineSig {
    let real = crate::types::ParamSig {
        mode: Mode::Value,
        ty: Type::Real,
    };
    RoutineSig {
        params: vec![real.clone(), real.clone(), real],
        ret: Some(Type::Real),
    }
}

/// A result type in the table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum R {
    None,
    Int,
    Real,
    Bool,
    Vector,
    Fig,
}

impl R {
    pub fn ty(self) -> Type {
        match self {
            R::None => Type::Void,
            R::Int => Type::Int,
            R::Real => Type::Real,
            R::Bool => Type::Bool,
            R::Vector => Type::Vector,
            R::Fig => Type::Fig,
        }
    }
}

/// One overload: fixed parameters, then optionally any number of `rest` parameters.
#[derive(Debug)]
pub struct Sig {
    pub params: &'static [P],
    pub rest: Option<P>,
    pub ret: R,
}

impl Sig {
    pub fn arity_ok(&self, n: usize) -> bool {
        if self.rest.is_some() {
            n >= self.params.len()
        } else {
            n == self.params.len()
        }
    }
}

#[derive(Debug)]
pub struct Builtin {
    /// Lower-case name (the lookup key).
    pub name: &'static str,
    pub id: B,
    pub kind: Kind,
    pub sigs: &'static [Sig],
}

impl Builtin {
    /// Whether a declaration with `n` parameters (`extern` lines) agrees with some overload.
    pub fn arity_ok(&self, n: usize) -> bool {
        self.sigs.iter().any(|s| s.arity_ok(n))
    }

    pub fn is_function(&self) -> bool {
        self.sigs.iter().any(|s| s.ret != R::None)
    }

    /// `name(params)` for each overload, for messages.
    pub fn describe(&self) -> String {
        let mut out = Vec::new();
        for s in self.sigs {
            let mut p: Vec<&str> = s.params.iter().map(|p| p.describe()).collect();
            if let Some(r) = s.rest {
                p.push(r.describe());
                p.push("…");
            }
            let ret = match s.ret {
                R::None => String::new(),
                r => format!(": {}", r.ty()),
            };
            out.push(format!("{}({}){}", self.name, p.join(", "), ret));
        }
        out.join(" or ")
    }
}

macro_rules! sig {
    ([$($p:ident),*] -> $r:ident) => { Sig { params: &[$(P::$p),*], rest: None, ret: R::$r } };
    ([$($p:ident),*] + $rest:ident -> $r:ident) => {
        Sig { params: &[$(P::$p),*], rest: Some(P::$rest), ret: R::$r }
    };
}

macro_rules! b {
    ($name:literal, $id:ident, $kind:ident, [$($s:expr),* $(,)?]) => {
        Builtin { name: $name, id: B::$id, kind: Kind::$kind, sigs: &[$($s),*] }
    };
}

/// Every built-in, in SPEC §4 order.
pub static BUILTINS: &[Builtin] = &[
    // Math.
    b!("abs", Abs, Pure, [sig!([Int] -> Int), sig!([Real] -> Real)]),
    b!("sqr", Sqr, Pure, [sig!([Int] -> Int), sig!([Real] -> Real)]),
    b!("sqrt", Sqrt, Pure, [sig!([Real] -> Real)]),
    b!("sin", Sin, Pure, [sig!([Real] -> Real)]),
    b!("cos", Cos, Pure, [sig!([Real] -> Real)]),
    b!("tan", Tan, Pure, [sig!([Real] -> Real)]),
    b!("arctan", Arctan, Pure, [sig!([Real] -> Real)]),
    b!("atan2", Atan2, Pure, [sig!([Real, Real] -> Real)]),
    b!("exp", Exp, Pure, [sig!([Real] -> Real)]),
    b!("ln", Ln, Pure, [sig!([Real] -> Real)]),
    b!("log10", Log10, Pure, [sig!([Real] -> Real)]),
    b!("pow", Pow, Pure, [sig!([Real, Real] -> Real)]),
    b!("floor", Floor, Pure, [sig!([Real] -> Int)]),
    b!("ceil", Ceil, Pure, [sig!([Real] -> Int)]),
    b!("trunc", Trunc, Pure, [sig!([Real] -> Int)]),
    b!("round", Round, Pure, [sig!([Real] -> Int)]),
    b!("frac", Frac, Pure, [sig!([Real] -> Real)]),
    b!(
        "min",
        Min,
        Pure,
        [sig!([Int, Int] -> Int), sig!([Real, Real] -> Real)]
    ),
    b!(
        "max",
        Max,
        Pure,
        [sig!([Int, Int] -> Int), sig!([Real, Real] -> Real)]
    ),
    b!(
        "clamp",
        Clamp,
        Pure,
        [
            sig!([Int, Int, Int] -> Int),
            sig!([Real, Real, Real] -> Real)
        ]
    ),
    b!(
        "mix",
        Mix,
        Pure,
        [
            sig!([Real, Real, Real] -> Real),
            sig!([Vector, Vector, Real] -> Vector)
        ]
    ),
    b!(
        "smoothstep",
        Smoothstep,
        Pure,
        [sig!([Real, Real, Real] -> Real)]
    ),
    // Vectors.
    b!("projx", ProjX, Pure, [sig!([Vector] -> Real)]),
    b!("projy", ProjY, Pure, [sig!([Vector] -> Real)]),
    b!("projz", ProjZ, Pure, [sig!([Vector] -> Real)]),
    b!("dot", Dot, Pure, [sig!([Vector, Vector] -> Real)]),
    b!("cross", Cross, Pure, [sig!([Vector, Vector] -> Vector)]),
    b!("norm", Norm, Pure, [sig!([Vector] -> Real)]),
    b!("normalize", Normalize, Pure, [sig!([Vector] -> Vector)]),
    b!("vec", Vec, Pure, [sig!([Real, Real, Real] -> Vector)]),
    // Random.
    b!("random", Random, Random, [sig!([] -> Real)]),
    b!("randomize", Randomize, Random, [sig!([Int] -> None)]),
    // Noise.
    b!(
        "hasard",
        Hasard,
        Pure,
        [
            sig!([Real, Real, Real] -> Real),
            sig!([Real, Real, Real, Real] -> Real)
        ]
    ),
    b!(
        "noise",
        Noise,
        Pure,
        [
            sig!([Real, Real, Real] -> Real),
            sig!([Real, Real, Real, Int] -> Real)
        ]
    ),
    b!(
        "fbm",
        Fbm,
        Pure,
        [
            sig!([Real, Real, Real, Int] -> Real),
            sig!([Real, Real, Real, Int, Int] -> Real)
        ]
    ),
    b!(
        "turbulence",
        Turbulence,
        Pure,
        [
            sig!([Real, Real, Real, Int] -> Real),
            sig!([Real, Real, Real, Int, Int] -> Real)
        ]
    ),
    // Figures.
    b!("sphere", Sphere, Scene, [sig!([Real, Int, Int] -> Fig)]),
    b!("cube", Cube, Scene, [sig!([Real] -> Fig)]),
    b!("box", Box, Scene, [sig!([Vector, Vector] -> Fig)]),
    b!(
        "cylinder",
        Cylinder,
        Scene,
        [sig!([Real, Real, Int] -> Fig)]
    ),
    b!("cone", Cone, Scene, [sig!([Real, Real, Int] -> Fig)]),
    b!("torus", Torus, Scene, [sig!([Real, Real, Int, Int] -> Fig)]),
    b!("lathe", Lathe, Scene, [sig!([VecArray, Int] -> Fig)]),
    b!(
        "grid",
        Grid,
        Scene,
        [sig!([Vector, Vector, Vector, Int, Int] -> Fig)]
    ),
    b!("load", Load, Scene, [sig!([Str] -> Fig)]),
    b!("merge", Merge, Scene, [sig!([Fig] + Fig -> Fig)]),
    b!("copy", Copy, Scene, [sig!([Fig] -> Fig)]),
    b!("translate", Translate, Scene, [sig!([Fig, Vector] -> None)]),
    b!(
        "rotate",
        Rotate,
        Scene,
        [sig!([Fig, Vector, Real, Vector] -> None)]
    ),
    b!(
        "scale",
        Scale,
        Scene,
        [sig!([Fig, Vector] -> None), sig!([Fig, Real] -> None)]
    ),
    b!(
        "putcolor",
        PutColor,
        Scene,
        [sig!([Fig, Real, Real, Real] -> None)]
    ),
    b!(
        "putrgb",
        PutRgb,
        Scene,
        [sig!([Fig, Real, Real, Real] -> None)]
    ),
    b!(
        "setrefl",
        SetRefl,
        Scene,
        [sig!([Fig, Int, Real, Real] -> None)]
    ),
    b!(
        "settransp",
        SetTransp,
        Scene,
        [sig!([Fig, Real, Real, Real] -> None)]
    ),
    b!("putnamefig", PutNameFig, Scene, [sig!([Fig, Str] -> None)]),
    b!(
        "extrema",
        Extrema,
        Scene,
        [sig!([Fig, VarVector, VarVector, VarVector, VarVector, VarVector, VarVector] -> None)]
    ),
    b!("nbpolygones", NbPolygones, Scene, [sig!([Fig] -> Int)]),
    // View and lights.
    b!(
        "perscam",
        PersCam,
        Scene,
        [sig!([Vector, Vector, Vector, Real] -> None)]
    ),
    b!(
        "parcam",
        ParCam,
        Scene,
        [sig!([Vector, Vector, Vector] -> None)]
    ),
    b!("window", Window, Scene, [sig!([Vector, Vector] -> None)]),
    b!(
        "viewport",
        Viewport,
        Scene,
        [sig!([Vector, Vector] -> None)]
    ),
    b!(
        "inqmaxviewport",
        InqMaxViewport,
        Scene,
        [sig!([] -> Vector)]
    ),
    b!("point", Point, Scene, [sig!([Int, Vector, Vector] -> None)]),
    b!("diffuse", Diffuse, Scene, [sig!([Vector] -> None)]),
    b!(
        "bckcolor",
        BckColor,
        Scene,
        [sig!([Real, Real, Real] -> None)]
    ),
    // Image.
    b!("resolution", Resolution, Scene, [sig!([Int, Int] -> None)]),
    b!("antialias", Antialias, Scene, [sig!([Int] -> None)]),
    b!("afftype", AffType, Scene, [sig!([Int] -> None)]),
    b!("surface", Surface, Scene, [sig!([Bool] -> None)]),
    // Texture.
    b!("settexture", SetTexture, Scene, [sig!([Bool] -> None)]),
    b!("setmodcoul", SetModCoul, Scene, [sig!([Bool] -> None)]),
    b!(
        "settransparency",
        SetTransparency,
        Scene,
        [sig!([Bool] -> None)]
    ),
    b!("settranspa", SetTransparency, Scene, [sig!([Bool] -> None)]),
    b!("setfog", SetFog, Scene, [sig!([Bool] -> None)]),
    b!(
        "init_text",
        InitText,
        Scene,
        [sig!([Fig, Real, Real, Real, Real, Real, Real] -> None)]
    ),
    b!(
        "init_text2",
        InitText2,
        Scene,
        [
            sig!([Fig, Real, Real, Real, Real, Real, Real, Fn3] -> None),
            sig!([Fig, Real, Real, Real, Real, Real, Real, Fn3, Int] -> None),
        ]
    ),
    b!("bumpfootprint", BumpFootprint, Scene, [sig!([Str] -> None)]),
    // Drawing (`draw` is a statement of its own).
    b!("image", Image, Scene, [sig!([] -> None)]),
    b!("clear", Clear, Scene, [sig!([] -> None)]),
    // Output.
    b!("writeln", Writeln, Output, [sig!([] + Any -> None)]),
    b!("write", Write, Output, [sig!([] + Any -> None)]),
    // Accepted, do nothing.
    b!("clearmonitor", ClearMonitor, NoOp, [sig!([] -> None)]),
    b!("monitor", Monitor, NoOp, [sig!([Int] -> None)]),
    // The report's file I/O: extern lines only.
    b!(
        "openfile",
        OpenFile,
        ExternOnly,
        [sig!([Any, Any, Any, Any] -> None)]
    ),
    b!(
        "closefile",
        CloseFile,
        ExternOnly,
        [sig!([Any, Any] -> None)]
    ),
    b!(
        "readbinfig",
        ReadBinFig,
        ExternOnly,
        [sig!([Any, Any] -> None)]
    ),
    // The transcription of ORANGE spells it READBINFOG.
    b!(
        "readbinfog",
        ReadBinFig,
        ExternOnly,
        [sig!([Any, Any] -> None)]
    ),
];

/// The table entry of an implementation id (the first, for ids with aliases).
pub fn by_id(id: B) -> &'static Builtin {
    static INDEX: std::sync::OnceLock<Vec<u16>> = std::sync::OnceLock::new();
    let index = INDEX.get_or_init(|| {
        let mut v = vec![u16::MAX; BUILTINS.len() + 1];
        for (i, b) in BUILTINS.iter().enumerate().rev() {
            let k = b.id as usize;
            if k >= v.len() {
                v.resize(k + 1, u16::MAX);
            }
            v[k] = i as u16;
        }
        v
    });
    let i = index.get(id as usize).copied().unwrap_or(u16::MAX);
    // Every id has an entry (checked by a test); the fallback keeps this total.
    BUILTINS.get(i as usize).unwrap_or(&BUILTINS[0])
}

/// Looks a built-in up by its lower-case key.
pub fn lookup(key: &str) -> Option<&'static Builtin> {
    BUILTINS.iter().find(|b| b.name == key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_lowercase_and_signatures_nonempty() {
        for (i, b) in BUILTINS.iter().enumerate() {
            assert_eq!(b.name, b.name.to_lowercase());
            assert!(!b.sigs.is_empty(), "{}", b.name);
            assert!(
                BUILTINS[i + 1..].iter().all(|o| o.name != b.name),
                "{} twice",
                b.name
            );
        }
        assert_eq!(lookup("init_text2").map(|b| b.id), Some(B::InitText2));
        for b in BUILTINS {
            assert_eq!(by_id(b.id).id, b.id, "{}", b.name);
        }
        assert_eq!(by_id(B::SetTransparency).name, "settransparency");
        assert!(lookup("hasard").is_some_and(|b| b.arity_ok(3) && b.arity_ok(4) && !b.arity_ok(5)));
    }
}
