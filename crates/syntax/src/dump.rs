//! A compact S-expression view of the syntax tree, one file item per line — for snapshot
//! tests here and in later stages, and for debugging. Spans are not shown. Knows nothing
//! about parsing.

use crate::ast::*;
use std::fmt::Write;

/// The whole file: header, then one line per item, then the main block.
pub fn file(f: &File) -> String {
    let mut out = String::new();
    if let Some(h) = &f.header {
        let kw = match h.kind {
            HeaderKind::Program => "program",
            HeaderKind::Module => "module",
        };
        let _ = write!(out, "({kw} {}", h.name.name);
        for p in &h.params {
            let _ = write!(out, " {}", p.name);
        }
        out.push_str(")\n");
    }
    for it in &f.items {
        item(&mut out, it);
        out.push('\n');
    }
    if let Some(b) = &f.main {
        out.push_str("(main");
        for s in &b.stmts {
            out.push(' ');
            stmt(&mut out, s);
        }
        out.push_str(")\n");
    }
    out
}

/// One expression.
pub fn expr_string(e: &Expr) -> String {
    let mut out = String::new();
    expr(&mut out, e);
    out
}

/// One statement.
pub fn stmt_string(s: &Stmt) -> String {
    let mut out = String::new();
    stmt(&mut out, s);
    out
}

fn item(out: &mut String, it: &Item) {
    match it {
        Item::Uses { path, .. } => {
            let _ = write!(out, "(uses {})", quote(path));
        }
        Item::Const(c) => {
            let _ = write!(out, "(const {}", c.name.name);
            if let Some(t) = &c.ty {
                out.push(' ');
                ty(out, t);
            }
            out.push(' ');
            expr(out, &c.value);
            out.push(')');
        }
        Item::Var(v) => {
            out.push_str("(var (");
            names(out, &v.names);
            out.push(')');
            match &v.ty {
                Some(t) => {
                    out.push(' ');
                    ty(out, t);
                }
                None => out.push_str(" _"),
            }
            if let Some(e) = &v.init {
                out.push_str(" := ");
                expr(out, e);
            }
            out.push(')');
        }
        Item::Param(p) => {
            let _ = write!(out, "(param {} ", p.name.name);
            ty(out, &p.ty);
            out.push(' ');
            expr(out, &p.default);
            if let Some(s) = &p.prompt {
                out.push(' ');
                out.push_str(&quote(s));
            }
            out.push(')');
        }
        Item::Routine(r) => routine(out, r),
        Item::Stmt(s) => stmt(out, s),
    }
}

fn names(out: &mut String, ns: &[Ident]) {
    for (i, n) in ns.iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        out.push_str(&n.name);
    }
}

fn kind_word(k: RoutineKind) -> &'static str {
    match k {
        RoutineKind::Function => "function",
        RoutineKind::Procedure => "procedure",
        RoutineKind::Transform => "transform",
    }
}

fn routine(out: &mut String, r: &Routine) {
    let _ = write!(out, "({} {} ", kind_word(r.kind), r.name.name);
    signature(out, &r.sig);
    match &r.body {
        RoutineBody::Extern => out.push_str(" extern"),
        RoutineBody::Block { decls, body } => {
            for d in decls {
                out.push(' ');
                item(out, d);
            }
            out.push_str(" (begin");
            for s in &body.stmts {
                out.push(' ');
                stmt(out, s);
            }
            out.push(')');
        }
    }
    out.push(')');
}

fn signature(out: &mut String, s: &Signature) {
    out.push('(');
    for (i, g) in s.params.iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        match g.mode {
            ParamMode::Value => out.push_str("(val "),
            ParamMode::Var => out.push_str("(var "),
            ParamMode::Routine(k) => {
                let _ = write!(out, "({} ", kind_word(k));
            }
        }
        names(out, &g.names);
        if let Some(t) = &g.ty {
            out.push_str(": ");
            ty(out, t);
        }
        if let Some(sig) = &g.sig {
            out.push(' ');
            signature(out, sig);
        }
        out.push(')');
    }
    out.push(')');
    if let Some(t) = &s.ret {
        out.push_str(": ");
        ty(out, t);
    }
}

fn ty(out: &mut String, t: &TypeExpr) {
    match t {
        TypeExpr::Named(i) => out.push_str(&i.name),
        TypeExpr::Array { lo, hi, elem, .. } => {
            out.push_str("(array ");
            expr(out, lo);
            out.push_str("..");
            expr(out, hi);
            out.push(' ');
            ty(out, elem);
            out.push(')');
        }
    }
}

fn stmt(out: &mut String, s: &Stmt) {
    match &s.kind {
        StmtKind::Empty => out.push_str("(empty)"),
        StmtKind::Assign { target, value } => {
            out.push_str("(:= ");
            expr(out, target);
            out.push(' ');
            expr(out, value);
            out.push(')');
        }
        StmtKind::Call { callee, args } => call(out, &callee.name, args),
        StmtKind::Block(b) => {
            out.push_str("(begin");
            for s in &b.stmts {
                out.push(' ');
                stmt(out, s);
            }
            out.push(')');
        }
        StmtKind::If {
            cond,
            then_branch,
            else_branch,
        } => {
            out.push_str("(if ");
            expr(out, cond);
            out.push(' ');
            stmt(out, then_branch);
            if let Some(e) = else_branch {
                out.push(' ');
                stmt(out, e);
            }
            out.push(')');
        }
        StmtKind::For {
            var,
            from,
            to,
            downto,
            body,
        } => {
            let _ = write!(out, "(for {} ", var.name);
            expr(out, from);
            out.push_str(if *downto { " downto " } else { " to " });
            expr(out, to);
            out.push(' ');
            stmt(out, body);
            out.push(')');
        }
        StmtKind::While { cond, body } => {
            out.push_str("(while ");
            expr(out, cond);
            out.push(' ');
            stmt(out, body);
            out.push(')');
        }
        StmtKind::Repeat { body, cond } => {
            out.push_str("(repeat (");
            for (i, s) in body.iter().enumerate() {
                if i > 0 {
                    out.push(' ');
                }
                stmt(out, s);
            }
            out.push_str(") ");
            expr(out, cond);
            out.push(')');
        }
        StmtKind::With { records, body } => {
            out.push_str("(with (");
            exprs(out, records);
            out.push_str(") ");
            stmt(out, body);
            out.push(')');
        }
        StmtKind::Draw(figs) => {
            out.push_str("(draw ");
            exprs(out, figs);
            out.push(')');
        }
    }
}

fn call(out: &mut String, name: &str, args: &[Expr]) {
    let _ = write!(out, "(call {name}");
    for a in args {
        out.push(' ');
        expr(out, a);
    }
    out.push(')');
}

fn exprs(out: &mut String, es: &[Expr]) {
    for (i, e) in es.iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        expr(out, e);
    }
}

fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "''"))
}

fn expr(out: &mut String, e: &Expr) {
    match &e.kind {
        ExprKind::Int(v) => {
            let _ = write!(out, "{v}");
        }
        ExprKind::Real(v) => {
            let _ = write!(out, "{v:?}");
        }
        ExprKind::Str(s) => out.push_str(&quote(s)),
        ExprKind::Bool(b) => {
            let _ = write!(out, "{b}");
        }
        ExprKind::Vector(cs) => {
            out.push_str("<<");
            exprs(out, cs);
            out.push_str(">>");
        }
        ExprKind::Name(i) => out.push_str(&i.name),
        ExprKind::Call { callee, args } => call(out, &callee.name, args),
        ExprKind::Field { base, field } => {
            out.push_str("(. ");
            expr(out, base);
            let _ = write!(out, " {})", field.name);
        }
        ExprKind::Index { base, index } => {
            out.push_str("(idx ");
            expr(out, base);
            out.push(' ');
            expr(out, index);
            out.push(')');
        }
        ExprKind::Unary { op, operand } => {
            let w = match op {
                UnaryOp::Neg => "neg",
                UnaryOp::Plus => "pos",
                UnaryOp::Not => "not",
            };
            let _ = write!(out, "({w} ");
            expr(out, operand);
            out.push(')');
        }
        ExprKind::Binary { op, lhs, rhs } => {
            let w = match op {
                BinaryOp::Add => "+",
                BinaryOp::Sub => "-",
                BinaryOp::Mul => "*",
                BinaryOp::Div => "/",
                BinaryOp::IntDiv => "div",
                BinaryOp::Mod => "mod",
                BinaryOp::And => "and",
                BinaryOp::Or => "or",
                BinaryOp::Eq => "=",
                BinaryOp::Ne => "<>",
                BinaryOp::Lt => "<",
                BinaryOp::Le => "<=",
                BinaryOp::Gt => ">",
                BinaryOp::Ge => ">=",
            };
            let _ = write!(out, "({w} ");
            expr(out, lhs);
            out.push(' ');
            expr(out, rhs);
            out.push(')');
        }
        ExprKind::Error => out.push_str("<error>"),
    }
}
