//! Runtime values of the interpreter: scalars, vectors, the built-in records, figure handles,
//! arrays, routine values and references (for `var` parameters and `with`). Knows nothing about
//! statements or the scene.

use crate::types::Type;
use glam::DVec3;
use std::fmt;
use std::sync::Arc;

/// A handle to a figure in the run's arena. `F2 := F1` copies the handle: both names then
/// denote the same figure (aliasing, as MIRA's pointer-based figures did); `copy(F)` makes a
/// new one.
pub type FigId = u32;

/// Where a stored value lives: a slot of the value stack (a local of some frame) or a global.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Root {
    Stack(u32),
    Global(u32),
}

/// Deepest path of field/index steps a place may have.
pub const MAX_PATH: usize = 8;

/// A storage location: a root and a path of field indices / array offsets into it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Place {
    pub root: Root,
    pub len: u8,
    pub path: [u32; MAX_PATH],
}

impl Place {
    pub fn new(root: Root) -> Place {
        Place {
            root,
            len: 0,
            path: [0; MAX_PATH],
        }
    }

    /// Appends one step; `false` when the path is full.
    pub fn push(&mut self, step: u32) -> bool {
        if (self.len as usize) < MAX_PATH {
            self.path[self.len as usize] = step;
            self.len += 1;
            true
        } else {
            false
        }
    }

    pub fn steps(&self) -> &[u32] {
        &self.path[..self.len as usize]
    }
}

/// A routine passed as a value (a function parameter).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RoutineVal {
    User(u32),
    /// The height function of figure n (MODIFCOUL's `hauteur`), supplied by the texture
    /// evaluator.
    FigureBump(u32),
}

#[derive(Clone, Debug, PartialEq)]
pub enum Value {
    Int(i64),
    Real(f64),
    Bool(bool),
    Str(Arc<str>),
    Vector(DVec3),
    Color(DVec3),
    RecCoul {
        coul: DVec3,
        w: f64,
        n: f64,
    },
    /// `None`: a `fig` variable never assigned.
    Fig(Option<FigId>),
    Array(Vec<Value>),
    Routine(RoutineVal),
    /// Only ever stored in a stack slot: a `var` parameter or a `with` record.
    Ref(Place),
}

impl Value {
    /// The initial value of a variable of type `ty` (SPEC §5: 0, false or '').
    pub fn default_of(ty: &Type) -> Value {
        match ty {
            Type::Int => Value::Int(0),
            Type::Real | Type::Error | Type::Void => Value::Real(0.0),
            Type::Bool => Value::Bool(false),
            Type::Str => Value::Str(Arc::from("")),
            Type::Vector => Value::Vector(DVec3::ZERO),
            Type::Color => Value::Color(DVec3::ZERO),
            Type::RecCoul => Value::RecCoul {
                coul: DVec3::ZERO,
                w: 0.0,
                n: 0.0,
            },
            Type::Fig => Value::Fig(None),
            Type::Array(a) => Value::Array(vec![Value::default_of(&a.elem); a.len()]),
            Type::Routine(_) => Value::Routine(RoutineVal::User(u32::MAX)),
        }
    }

    pub fn as_real(&self) -> f64 {
        match self {
            Value::Real(r) => *r,
            Value::Int(i) => *i as f64,
            _ => 0.0,
        }
    }

    pub fn as_int(&self) -> i64 {
        match self {
            Value::Int(i) => *i,
            Value::Real(r) => *r as i64,
            _ => 0,
        }
    }

    pub fn as_bool(&self) -> bool {
        matches!(self, Value::Bool(true))
    }

    pub fn as_vec(&self) -> DVec3 {
        match self {
            Value::Vector(v) | Value::Color(v) => *v,
            _ => DVec3::ZERO,
        }
    }

    pub fn as_str(&self) -> &str {
        match self {
            Value::Str(s) => s,
            _ => "",
        }
    }

    /// Field `i` of a record-like value (see [`Type::field`]).
    pub fn field(&self, i: u8) -> Option<Value> {
        match self {
            Value::Vector(v) => Some(Value::Real(v[i as usize % 3])),
            Value::Color(v) => Some(Value::Real(v[i as usize % 3])),
            Value::RecCoul { coul, w, n } => Some(match i {
                0 => Value::Color(*coul),
                1 => Value::Real(*w),
                _ => Value::Real(*n),
            }),
            _ => None,
        }
    }
}

/// String equality as the language defines it: trailing blanks are ignored (SPEC §2).
pub fn str_eq(a: &str, b: &str) -> bool {
    a.trim_end_matches(' ') == b.trim_end_matches(' ')
}

pub fn str_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    a.trim_end_matches(' ').cmp(b.trim_end_matches(' '))
}

/// Formats a real the way `eval` and `writeln` print it: the shortest text that reads back
/// as the same number (`0.4375`, `1`, `1e-7`).
pub fn fmt_real(r: f64) -> String {
    format!("{r}")
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Value::Int(i) => write!(f, "{i}"),
            Value::Real(r) => f.write_str(&fmt_real(*r)),
            Value::Bool(b) => write!(f, "{b}"),
            Value::Str(s) => f.write_str(s),
            Value::Vector(v) => {
                write!(
                    f,
                    "<<{}, {}, {}>>",
                    fmt_real(v.x),
                    fmt_real(v.y),
                    fmt_real(v.z)
                )
            }
            Value::Color(v) => {
                write!(
                    f,
                    "color({}, {}, {})",
                    fmt_real(v.x),
                    fmt_real(v.y),
                    fmt_real(v.z)
                )
            }
            Value::RecCoul { coul, w, n } => write!(
                f,
                "reccoul(color({}, {}, {}), {}, {})",
                fmt_real(coul.x),
                fmt_real(coul.y),
                fmt_real(coul.z),
                fmt_real(*w),
                fmt_real(*n)
            ),
            Value::Fig(Some(id)) => write!(f, "<figure {}>", id + 1),
            Value::Fig(None) => f.write_str("<no figure>"),
            Value::Array(items) => {
                f.write_str("[")?;
                for (i, v) in items.iter().enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    write!(f, "{v}")?;
                }
                f.write_str("]")
            }
            Value::Routine(_) => f.write_str("<routine>"),
            Value::Ref(_) => f.write_str("<reference>"),
        }
    }
}
