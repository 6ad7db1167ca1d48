//! The checked program: every name resolved (locals to frame slots, globals to indices,
//! built-ins to their [`B`] id), every expression typed, every node with its [`Span`], integer
//! → real widening explicit, operators specialised by operand type. The interpreter runs it;
//! crate shade lowers the texture functions from it. Knows nothing about source text.

use crate::builtins::B;
use crate::types::{RoutineSig, Type};
use crate::value::Value;
use soltex_syntax::Span;
use std::sync::Arc;

pub type RoutineId = u32;
pub type GlobalId = u32;
pub type Slot = u32;

/// The whole checked program: its globals, its routines and the script body.
#[derive(Debug, Default)]
pub struct Hir {
    pub globals: Vec<Global>,
    pub routines: Vec<Routine>,
    /// Global initialisers and statements of every file, modules first, in source order.
    pub main: Body,
    /// The routines the renderer calls (SPEC §5), when the program defines them.
    pub bump: Option<RoutineId>,
    pub modifcoul: Option<RoutineId>,
    pub fog: Option<RoutineId>,
    /// Every routine reachable from BUMP, MODIFCOUL, FOG or a function passed to
    /// `init_text2` (what the texture compiler must lower), in id order.
    pub texture_routines: Vec<RoutineId>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GlobalKind {
    Var,
    /// A `param` (overridable by `--set`; its default and prompt are in
    /// [`crate::check::ParamDef`]).
    Param,
}

#[derive(Debug)]
pub struct Global {
    pub name: String,
    pub ty: Type,
    pub kind: GlobalKind,
    pub span: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LocalKind {
    Param,
    VarParam,
    RoutineParam,
    /// A function's result variable.
    Result,
    Var,
    /// A compiler temporary (a `with` record reference, a `for` bound).
    Hidden,
}

#[derive(Debug, Clone)]
pub struct Local {
    pub name: String,
    pub ty: Type,
    pub kind: LocalKind,
}

/// A frame layout and the statements run in it. Parameters occupy the first slots in order,
/// then the result (functions), then the locals and temporaries.
#[derive(Debug, Default)]
pub struct Body {
    pub frame: Vec<Local>,
    pub stmts: Vec<Stmt>,
}

#[derive(Debug)]
pub struct Routine {
    pub name: String,
    pub key: String,
    pub sig: Arc<RoutineSig>,
    pub result: Option<Slot>,
    pub body: Body,
    pub span: Span,
}

#[derive(Debug)]
pub struct Stmt {
    pub kind: StmtKind,
    pub span: Span,
}

#[derive(Debug)]
pub enum StmtKind {
    Assign {
        target: PlaceExpr,
        value: Expr,
    },
    Call(Call),
    If {
        cond: Expr,
        then_branch: Vec<Stmt>,
        else_branch: Vec<Stmt>,
    },
    /// `var` is an integer place; `limit` a hidden slot holding the evaluated bound.
    For {
        var: PlaceExpr,
        from: Expr,
        to: Expr,
        limit: Slot,
        downto: bool,
        body: Vec<Stmt>,
    },
    While {
        cond: Expr,
        body: Vec<Stmt>,
    },
    Repeat {
        body: Vec<Stmt>,
        cond: Expr,
    },
    /// Binds a reference to `record` in `slot` for the body (fields then resolve through it).
    With {
        slot: Slot,
        record: PlaceExpr,
        body: Vec<Stmt>,
    },
    Draw(Vec<Expr>),
}

/// A storage location expression (assignment target, `var` argument, `with` record).
#[derive(Debug, Clone)]
pub enum PlaceExpr {
    Local(Slot),
    Global(GlobalId),
    Field(Box<PlaceExpr>, u8),
    Index {
        base: Box<PlaceExpr>,
        index: Box<Expr>,
        lo: i64,
        hi: i64,
    },
}

#[derive(Debug, Clone)]
pub struct Expr {
    pub kind: ExprKind,
    pub ty: Type,
    pub span: Span,
}

#[derive(Debug, Clone)]
pub enum ExprKind {
    Lit(Value),
    /// Reads a place.
    Place(PlaceExpr),
    /// A field of a computed record (`f(x).x`).
    FieldOf(Box<Expr>, u8),
    /// An element of a computed array.
    IndexOf {
        base: Box<Expr>,
        index: Box<Expr>,
        lo: i64,
        hi: i64,
    },
    /// Integer → real.
    Widen(Box<Expr>),
    /// `<<x, y, z>>` (real components; a missing z is a literal 0).
    Vector(Box<[Expr; 3]>),
    Unary(UnOp, Box<Expr>),
    Binary(BinOp, Box<Expr>, Box<Expr>),
    Call(Box<Call>),
    /// A routine passed as a value.
    Routine(RoutineRef),
}

#[derive(Debug, Clone, Copy)]
pub enum RoutineRef {
    User(RoutineId),
    /// A routine parameter of the current routine, passed on.
    Local(Slot),
}

#[derive(Debug, Clone)]
pub struct Call {
    pub callee: Callee,
    pub args: Vec<Arg>,
    pub span: Span,
}

#[derive(Debug, Clone, Copy)]
pub enum Callee {
    User(RoutineId),
    Builtin(B),
    /// A call through a routine parameter held in a slot.
    Param(Slot),
}

#[derive(Debug, Clone)]
pub enum Arg {
    Value(Expr),
    Var(PlaceExpr, Span),
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnOp {
    NegInt,
    NegReal,
    NegVec,
    Not,
}

/// The operand family of a comparison.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CmpTy {
    Int,
    Real,
    Bool,
    Str,
    Vec,
    Fig,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CmpOp {
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinOp {
    AddInt,
    SubInt,
    MulInt,
    /// `div`: truncating toward zero.
    DivInt,
    Mod,
    AddReal,
    SubReal,
    MulReal,
    DivReal,
    AddVec,
    SubVec,
    /// vector * real
    MulVecReal,
    /// real * vector
    MulRealVec,
    DivVecReal,
    And,
    Or,
    Cmp(CmpOp, CmpTy),
}
