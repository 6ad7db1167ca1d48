//! The syntax tree of a scene file or module. Every node carries a [`Span`]. Names are kept as
//! written and as a lower-cased key (the language is case-insensitive). Knows nothing about
//! types or name resolution.

use crate::span::Span;

/// A name as written, with its case-folded lookup key.
#[derive(Clone, Debug, PartialEq)]
pub struct Ident {
    pub name: String,
    /// `name` lower-cased: the key for every lookup.
    pub key: String,
    pub span: Span,
}

impl Ident {
    pub fn new(name: impl Into<String>, span: Span) -> Ident {
        let name = name.into();
        Ident {
            key: name.to_lowercase(),
            name,
            span,
        }
    }
}

/// A whole file: optional `program`/`module` header, declarations and top-level statements in
/// source order, and the optional main `begin … end.` block.
#[derive(Clone, Debug, PartialEq)]
pub struct File {
    pub header: Option<Header>,
    pub items: Vec<Item>,
    pub main: Option<Block>,
    pub span: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HeaderKind {
    Program,
    Module,
}

/// `program NAME(a, b);` or `module NAME(a, b);`
#[derive(Clone, Debug, PartialEq)]
pub struct Header {
    pub kind: HeaderKind,
    pub name: Ident,
    pub params: Vec<Ident>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum Item {
    /// `uses 'file.stx';` (several strings may follow one `uses`: one item each).
    Uses {
        path: String,
        span: Span,
    },
    /// One entry of a `const` section: `NAME [: type] = expr;`
    Const(ConstDecl),
    /// One entry of a `var` section: `a, b: type;` or `a := expr;` or `a: type := expr;`
    Var(VarDecl),
    /// One entry of a `param` section: `NAME: type := default 'prompt';`
    Param(ParamDecl),
    Routine(Routine),
    /// A statement at file level (the flat script form of SPEC §3).
    Stmt(Stmt),
}

#[derive(Clone, Debug, PartialEq)]
pub struct ConstDecl {
    pub name: Ident,
    pub ty: Option<TypeExpr>,
    pub value: Expr,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct VarDecl {
    pub names: Vec<Ident>,
    pub ty: Option<TypeExpr>,
    pub init: Option<Expr>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct ParamDecl {
    pub name: Ident,
    pub ty: TypeExpr,
    pub default: Expr,
    pub prompt: Option<String>,
    /// `range LO..HI` after the prompt: the span a control of `soltex serve` offers.
    pub range: Option<(Expr, Expr)>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum TypeExpr {
    /// `real`, `integer`, `vector`, `fig`, `reccoul`, … (resolved by the checker).
    Named(Ident),
    /// `array[lo..hi] of T`
    Array {
        lo: Box<Expr>,
        hi: Box<Expr>,
        elem: Box<TypeExpr>,
        span: Span,
    },
}

impl TypeExpr {
    pub fn span(&self) -> Span {
        match self {
            TypeExpr::Named(i) => i.span,
            TypeExpr::Array { span, .. } => *span,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RoutineKind {
    Function,
    Procedure,
    /// MIRA's `transform`: a procedure whose first, implicit parameter is a figure.
    Transform,
}

/// A routine's signature: parameters and result type (functions only).
#[derive(Clone, Debug, PartialEq)]
pub struct Signature {
    pub params: Vec<ParamGroup>,
    pub ret: Option<TypeExpr>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Routine {
    pub kind: RoutineKind,
    pub name: Ident,
    pub sig: Signature,
    pub body: RoutineBody,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum RoutineBody {
    /// `; extern;` (or `external` / `forward`): names a built-in or a module routine.
    Extern,
    /// Local declarations (const/var sections, nested routines) and the body.
    Block { decls: Vec<Item>, body: Block },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ParamMode {
    Value,
    /// `var x: T` — by reference.
    Var,
    /// `function f(x: real): real` or `procedure p(...)` — a routine parameter.
    Routine(RoutineKind),
}

/// `a, b: real` · `var c: vector` · `function hauteur(x, y, z: real): real`
#[derive(Clone, Debug, PartialEq)]
pub struct ParamGroup {
    pub mode: ParamMode,
    pub names: Vec<Ident>,
    /// The type of value and var parameters (`None` only for routine parameters).
    pub ty: Option<TypeExpr>,
    /// The signature of a routine parameter.
    pub sig: Option<Box<Signature>>,
    pub span: Span,
}

/// `begin … end`
#[derive(Clone, Debug, PartialEq)]
pub struct Block {
    pub stmts: Vec<Stmt>,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Stmt {
    pub kind: StmtKind,
    pub span: Span,
}

#[derive(Clone, Debug, PartialEq)]
pub enum StmtKind {
    Empty,
    /// `target := value` — target is a name, field access or index.
    Assign {
        target: Expr,
        value: Expr,
    },
    /// A procedure call, `p` or `p(a, b)`.
    Call {
        callee: Ident,
        args: Vec<Expr>,
    },
    Block(Block),
    If {
        cond: Expr,
        then_branch: Box<Stmt>,
        else_branch: Option<Box<Stmt>>,
    },
    For {
        var: Ident,
        from: Expr,
        to: Expr,
        downto: bool,
        body: Box<Stmt>,
    },
    While {
        cond: Expr,
        body: Box<Stmt>,
    },
    Repeat {
        body: Vec<Stmt>,
        cond: Expr,
    },
    /// `with r1, r2 do stmt`
    With {
        records: Vec<Expr>,
        body: Box<Stmt>,
    },
    /// `draw F1, F2, …`
    Draw(Vec<Expr>),
}

#[derive(Clone, Debug, PartialEq)]
pub struct Expr {
    pub kind: ExprKind,
    pub span: Span,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnaryOp {
    Neg,
    Plus,
    Not,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BinaryOp {
    Add,
    Sub,
    Mul,
    /// `/`: always real division.
    Div,
    /// `div`: integer division truncating toward zero.
    IntDiv,
    Mod,
    And,
    Or,
    Eq,
    Ne,
    Lt,
    Le,
    Gt,
    Ge,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ExprKind {
    Int(i64),
    Real(f64),
    Str(String),
    Bool(bool),
    /// `<<x, y, z>>` or `<<x, y>>` (z = 0).
    Vector(Vec<Expr>),
    /// A bare name: a variable, a constant, or a call of a routine without parameters.
    Name(Ident),
    Call {
        callee: Ident,
        args: Vec<Expr>,
    },
    Field {
        base: Box<Expr>,
        field: Ident,
    },
    Index {
        base: Box<Expr>,
        index: Box<Expr>,
    },
    Unary {
        op: UnaryOp,
        operand: Box<Expr>,
    },
    Binary {
        op: BinaryOp,
        lhs: Box<Expr>,
        rhs: Box<Expr>,
    },
    /// Stands in for an expression that failed to parse (already reported).
    Error,
}
