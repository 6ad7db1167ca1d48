//! The checked types of the scene language (SPEC §3) and the field layout of its built-in
//! records. Knows nothing about values or evaluation.

use std::fmt;
use std::sync::Arc;

/// A resolved type. `Error` stands in for a type that could not be determined (already
/// reported): it is compatible with everything so that one mistake gives one message.
#[derive(Clone, Debug, PartialEq)]
pub enum Type {
    Int,
    Real,
    Bool,
    /// `alfa`: a name (MIRA's blank-padded `PACKED ARRAY OF CHAR`).
    Str,
    Vector,
    /// `color`: fields r, g, b (h, l, s are accepted as aliases, for the report's variant record).
    Color,
    /// `reccoul`: fields coul: color; w, n: real.
    RecCoul,
    Fig,
    Array(Arc<ArrayType>),
    /// A routine parameter (`function hauteur(x, y, z: real): real`).
    Routine(Arc<RoutineSig>),
    /// The "type" of a procedure call used as an expression.
    Void,
    Error,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ArrayType {
    pub lo: i64,
    pub hi: i64,
    pub elem: Type,
}

impl ArrayType {
    pub fn len(&self) -> usize {
        (self.hi - self.lo + 1).max(0) as usize
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    Value,
    Var,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ParamSig {
    pub mode: Mode,
    pub ty: Type,
}

/// A routine's signature as the checker sees it (names dropped).
#[derive(Clone, Debug, PartialEq)]
pub struct RoutineSig {
    pub params: Vec<ParamSig>,
    /// `Some` for functions.
    pub ret: Option<Type>,
}

impl Type {
    pub fn is_error(&self) -> bool {
        matches!(self, Type::Error)
    }

    pub fn is_numeric(&self) -> bool {
        matches!(self, Type::Int | Type::Real | Type::Error)
    }

    /// Whether a value of type `from` may be stored where `self` is expected, possibly after
    /// integer → real widening.
    pub fn accepts(&self, from: &Type) -> bool {
        self == from
            || self.is_error()
            || from.is_error()
            || (*self == Type::Real && *from == Type::Int)
    }

    /// Field index and type of `name` (a lower-cased key) in a record-like type.
    /// Vectors: x, y, z → 0, 1, 2. Colours: r, g, b (aliases h, l, s) → 0, 1, 2.
    /// `reccoul`: coul → 0, w → 1, n → 2.
    pub fn field(&self, name: &str) -> Option<(u8, Type)> {
        match self {
            Type::Vector => match name {
                "x" => Some((0, Type::Real)),
                "y" => Some((1, Type::Real)),
                "z" => Some((2, Type::Real)),
                _ => None,
            },
            Type::Color => match name {
                "r" | "h" => Some((0, Type::Real)),
                "g" | "l" => Some((1, Type::Real)),
                "b" | "s" => Some((2, Type::Real)),
                _ => None,
            },
            Type::RecCoul => match name {
                "coul" => Some((0, Type::Color)),
                "w" => Some((1, Type::Real)),
                "n" => Some((2, Type::Real)),
                _ => None,
            },
            _ => None,
        }
    }

    pub fn field_names(&self) -> &'static str {
        match self {
            Type::Vector => "x, y, z",
            Type::Color => "r, g, b (or h, l, s)",
            Type::RecCoul => "coul, w, n",
            _ => "none",
        }
    }

    pub fn is_record(&self) -> bool {
        matches!(self, Type::Vector | Type::Color | Type::RecCoul)
    }
}

impl fmt::Display for Type {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Type::Int => f.write_str("integer"),
            Type::Real => f.write_str("real"),
            Type::Bool => f.write_str("boolean"),
            Type::Str => f.write_str("alfa"),
            Type::Vector => f.write_str("vector"),
            Type::Color => f.write_str("color"),
            Type::RecCoul => f.write_str("reccoul"),
            Type::Fig => f.write_str("fig"),
            Type::Array(a) => write!(f, "array[{}..{}] of {}", a.lo, a.hi, a.elem),
            Type::Routine(s) => {
                f.write_str(if s.ret.is_some() {
                    "function("
                } else {
                    "procedure("
                })?;
                for (i, p) in s.params.iter().enumerate() {
                    if i > 0 {
                        f.write_str("; ")?;
                    }
                    if p.mode == Mode::Var {
                        f.write_str("var ")?;
                    }
                    write!(f, "{}", p.ty)?;
                }
                f.write_str(")")?;
                if let Some(r) = &s.ret {
                    write!(f, ": {r}")?;
                }
                Ok(())
            }
            Type::Void => f.write_str("no value (a procedure)"),
            Type::Error => f.write_str("<error>"),
        }
    }
}
