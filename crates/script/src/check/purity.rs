//! The purity rule (docs/language.md): texture functions, and everything they call, may not assign
//! globals nor build the scene. Bodies record their effects and calls here; the rule is checked
//! once every body is, from the texture entry points.

use super::*;

/// What a routine does that a texture function may not.
#[derive(Clone, Debug)]
pub(super) enum Effect {
    GlobalWrite(String),
    Builtin(&'static str, Kind),
}

impl<'a> Checker<'a> {
    /// Texture functions and everything they call may not assign globals nor build the scene
    /// (docs/language.md).
    /// Returns every routine reachable from a root.
    pub(super) fn check_purity(&mut self, roots: &[(RoutineId, String)]) -> Vec<RoutineId> {
        let n = self.routines.len();
        let mut reported = vec![false; n];
        let mut reachable = vec![false; n];
        for (root, what) in roots {
            // Breadth-first from the root, remembering how each routine was reached.
            let mut parent: Vec<Option<RoutineId>> = vec![None; n];
            let mut seen = vec![false; n];
            let mut queue = std::collections::VecDeque::from([*root]);
            seen[*root as usize] = true;
            while let Some(r) = queue.pop_front() {
                reachable[r as usize] = true;
                if !reported[r as usize] && !self.effects[r as usize].is_empty() {
                    reported[r as usize] = true;
                    let mut chain = vec![self.routines[r as usize].ast.name.name.clone()];
                    let mut at = r;
                    while let Some(p) = parent[at as usize] {
                        chain.push(self.routines[p as usize].ast.name.name.clone());
                        at = p;
                    }
                    chain.reverse();
                    let effects = self.effects[r as usize].clone();
                    for (e, span) in effects {
                        let msg = match e {
                            Effect::GlobalWrite(g) => {
                                format!("texture functions may not assign the global `{g}`")
                            }
                            Effect::Builtin(b, Kind::Scene) => {
                                format!("texture functions may not call `{b}`: it builds the scene")
                            }
                            Effect::Builtin(b, Kind::Random) => {
                                format!(
                                    "texture functions may not call `{b}`: use hasard or noise, which are deterministic"
                                )
                            }
                            Effect::Builtin(b, _) => {
                                format!("texture functions may not call `{b}`")
                            }
                        };
                        self.diags.push(
                            Diagnostic::error(msg, span)
                                .with_note(format!("reached from {what}: {}", chain.join(" → ")))
                                .with_note("texture functions run during rendering, where globals are frozen (read-only)"),
                        );
                    }
                }
                for &c in &self.calls[r as usize] {
                    if (c as usize) < n && !seen[c as usize] {
                        seen[c as usize] = true;
                        parent[c as usize] = Some(r);
                        queue.push_back(c);
                    }
                }
            }
        }
        (0..n as RoutineId)
            .filter(|&r| reachable[r as usize])
            .collect()
    }

    pub(super) fn owner(&self, cx: &Ctx) -> usize {
        cx.routine.map_or(self.main_owner, |r| r as usize)
    }

    pub(super) fn effect(&mut self, cx: &Ctx, e: Effect, span: Span) {
        let o = self.owner(cx);
        if let Some(v) = self.effects.get_mut(o) {
            v.push((e, span));
        }
    }

    pub(super) fn note_call(&mut self, cx: &Ctx, id: RoutineId) {
        let o = self.owner(cx);
        if let Some(v) = self.calls.get_mut(o) {
            v.push(id);
        }
    }

    pub(super) fn note_place_write(&mut self, cx: &Ctx, p: &PlaceExpr, span: Span) {
        let mut at = p;
        loop {
            match at {
                PlaceExpr::Local(s) => match cx.with_places.get(s) {
                    Some(p) => at = p,
                    None => return,
                },
                PlaceExpr::Global(g) => {
                    let name = self.global_defs[*g as usize].name.clone();
                    self.effect(cx, Effect::GlobalWrite(name), span);
                    return;
                }
                PlaceExpr::Field(b, _) => at = b,
                PlaceExpr::Index { base, .. } => at = base,
            }
        }
    }
}
