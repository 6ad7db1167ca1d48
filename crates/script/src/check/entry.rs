//! The texture entry points: the signatures the renderer calls BUMP, MODIFCOUL and FOG with.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn sig_of(&self, id: RoutineId) -> Arc<RoutineSig> {
        self.routines[id as usize].sig.clone().unwrap_or_else(|| {
            Arc::new(RoutineSig {
                params: vec![],
                ret: None,
            })
        })
    }

    pub(super) fn sig_error(&mut self, id: RoutineId, what: &str, expected: &str) {
        let r = self.routines[id as usize].ast;
        self.diags.push(
            Diagnostic::error(
                format!("{what} does not have the signature the renderer calls it with"),
                r.name.span,
            )
            .with_note(format!("expected: {expected}")),
        );
    }

    pub(super) fn check_bump_sig(&mut self, id: RoutineId) {
        let s = self.sig_of(id);
        let real =
            |p: &ParamSig| p.mode == Mode::Value && p.ty.accepts(&Type::Real) && p.ty != Type::Int;
        let ok = (s.params.len() == 3 || s.params.len() == 4)
            && s.params[..3].iter().all(real)
            && s.params
                .get(3)
                .is_none_or(|p| p.ty == Type::Str || p.ty.is_error())
            && s.ret
                .as_ref()
                .is_some_and(|t| *t == Type::Real || t.is_error());
        if !ok {
            self.sig_error(
                id,
                "BUMP",
                "function bump(x, y, z: real [; var nom: alfa]): real",
            );
        }
    }

    pub(super) fn check_modifcoul_sig(&mut self, id: RoutineId) {
        let s = self.sig_of(id);
        let want: [(Option<Mode>, Type); 10] = [
            (Some(Mode::Value), Type::Vector),
            (Some(Mode::Value), Type::Vector),
            (Some(Mode::Value), Type::Vector),
            (
                Some(Mode::Value),
                Type::Routine(Arc::new(builtins::fn3_sig())),
            ),
            (None, Type::Str),
            (Some(Mode::Var), Type::RecCoul),
            (Some(Mode::Var), Type::Real),
            (Some(Mode::Var), Type::Real),
            (Some(Mode::Var), Type::Real),
            (Some(Mode::Var), Type::Bool),
        ];
        let ok = s.params.len() == 10
            && s.ret.is_none()
            && s.params.iter().zip(want.iter()).all(|(p, (m, t))| {
                m.is_none_or(|m| m == p.mode) && (p.ty == *t || p.ty.is_error())
            });
        if !ok {
            self.sig_error(
                id,
                "MODIFCOUL",
                "procedure modifcoul(oldcoord, coord, normale: vector; function hauteur(x, y, z: real): real; \
                 var nom: alfa; var couleur: reccoul; var tmin, tmax, m: real; var trans: boolean)",
            );
        }
    }

    pub(super) fn check_fog_sig(&mut self, id: RoutineId) {
        let s = self.sig_of(id);
        let ok = s.params.len() == 3
            && s.ret.is_none()
            && s.params[0]
                == ParamSig {
                    mode: Mode::Value,
                    ty: Type::Vector,
                }
            && s.params[1]
                == ParamSig {
                    mode: Mode::Value,
                    ty: Type::Vector,
                }
            && s.params[2]
                == ParamSig {
                    mode: Mode::Var,
                    ty: Type::Color,
                };
        if !ok {
            self.sig_error(
                id,
                "FOG",
                "procedure fog(point, oeil: vector; var cc: color)",
            );
        }
    }
}
