//! Register allocation of generated code: renumbers the VM registers so that values whose
//! live ranges do not overlap share a slot of the register file.
//!
//! Code generation names one VM register per IR value (plus temporaries), so a specialised
//! function with its loops unrolled may use a hundred registers or more — at 64 lanes each,
//! a register file larger than the first-level cache. This pass shrinks it to the number of
//! values live at once.
//!
//! The live range of a register is taken as the span of instruction indices from its first to
//! its last mention, widened to cover a whole loop body whenever it meets one (a value read
//! in the next iteration must survive the back edge). Forward jumps (`SkipIfNone`, the
//! `Jump` over an else side) only skip code, which cannot make a value live outside that
//! span. Registers the caller or the VM sees — inputs, outputs, constants, the iteration
//! counter — keep slots of their own for the whole call.
//!
//! Sharing a slot never changes what a lane computes: generated code writes every lane before
//! it reads it (which is also why the register file need not be cleared between calls), so
//! whatever an earlier value left in a slot is never observed. The tests compare random
//! programs with and without this pass, bit for bit.

use crate::vm::{CodeParts, Inst, R};

/// The registers the caller or the VM sees, which keep slots of their own: inputs, outputs,
/// the iteration counter and the constants, in that order.
fn pinned(code: &CodeParts) -> impl Iterator<Item = R> + '_ {
    code.inputs
        .iter()
        .chain(&code.outputs)
        .chain(&code.iter_reg)
        .copied()
        .chain(code.consts.iter().map(|&(r, _)| r))
}

/// Copy coalescing: `t := op(…); v := t` with the temporary `t` mentioned nowhere else
/// becomes `v := op(…)` (every op reads its operands before it writes, chunk by chunk, so `v`
/// may be among them). Only when no jump lands on the copy, so both instructions always run
/// together. Jump targets are renumbered.
fn coalesce_copies(code: &mut CodeParts) {
    let n = code.nregs as usize;
    let mut is_pinned = vec![false; n];
    for r in pinned(code) {
        if let Some(p) = is_pinned.get_mut(r as usize) {
            *p = true;
        }
    }
    let mut mentions = vec![0usize; n];
    let mut targets = vec![false; code.insts.len() + 1];
    for inst in code.insts.iter_mut() {
        inst.for_each_reg(|r| {
            if let Some(m) = mentions.get_mut(*r as usize) {
                *m += 1;
            }
        });
        if let Some(&mut t) = inst.target_mut() {
            targets[t as usize] = true;
        }
    }
    let mut remove = vec![false; code.insts.len()];
    for k in 1..code.insts.len() {
        let Inst::Copy { d, a } = code.insts[k] else {
            continue;
        };
        let a_ok = a != d && !is_pinned[a as usize] && mentions[a as usize] == 2;
        if !a_ok || targets[k] || remove[k - 1] {
            continue;
        }
        if let Some(w) = code.insts[k - 1].dest_mut()
            && *w == a
        {
            *w = d;
            remove[k] = true;
        }
    }
    if !remove.iter().any(|&r| r) {
        return;
    }
    // New index of every old position (len included, a valid jump target).
    let mut new_index = Vec::with_capacity(code.insts.len() + 1);
    let mut kept = 0u32;
    for &r in &remove {
        new_index.push(kept);
        kept += u32::from(!r);
    }
    new_index.push(kept);
    let old = std::mem::take(&mut code.insts);
    code.insts = old
        .into_iter()
        .zip(&remove)
        .filter(|(_, r)| !**r)
        .map(|(mut i, _)| {
            if let Some(t) = i.target_mut() {
                *t = new_index[*t as usize];
            }
            i
        })
        .collect();
}

/// Renumbers `code`'s registers (see the module documentation), after coalescing copies into
/// the instruction that computed their value. `code` must be valid (it was a [`Code`]).
pub fn compact(code: &mut CodeParts) {
    coalesce_copies(code);
    let n = code.nregs as usize;
    // Live spans (first, last mention); None = never mentioned.
    let mut span: Vec<Option<(usize, usize)>> = vec![None; n];
    for (k, inst) in code.insts.iter_mut().enumerate() {
        inst.for_each_reg(|r| {
            if let Some(s) = span.get_mut(*r as usize) {
                *s = Some(match *s {
                    None => (k, k),
                    Some((a, b)) => (a.min(k), b.max(k)),
                });
            }
        });
    }
    // Loop bodies: every backward jump closes one, from its target to the jump itself.
    let loops: Vec<(usize, usize)> = code
        .insts
        .iter()
        .enumerate()
        .filter_map(|(k, i)| match *i {
            Inst::Jump { to } if (to as usize) <= k => Some((to as usize, k)),
            _ => None,
        })
        .collect();
    loop {
        let mut changed = false;
        for s in span.iter_mut().flatten() {
            for &(top, end) in &loops {
                if s.0 <= end && s.1 >= top && (s.0 > top || s.1 < end) {
                    *s = (s.0.min(top), s.1.max(end));
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    // Pinned registers, in a fixed order: the caller's and the VM's.
    let mut map: Vec<Option<R>> = vec![None; n];
    let mut next: R = 0;
    let mut pin = |r: R, map: &mut Vec<Option<R>>| {
        if let Some(m) = map.get_mut(r as usize)
            && m.is_none()
        {
            *m = Some(next);
            next += 1;
        }
    };
    for r in pinned(code) {
        pin(r, &mut map);
    }
    // Linear scan over the others, by start of span; a slot is free once its last value's
    // span has ended strictly before the new one starts.
    let mut order: Vec<usize> = (0..n)
        .filter(|&r| map[r].is_none() && span[r].is_some())
        .collect();
    order.sort_by_key(|&r| span[r].map(|s| s.0));
    let mut active: Vec<(usize, R)> = Vec::new(); // (end of span, slot)
    let mut free: Vec<R> = Vec::new();
    for r in order {
        let Some((start, end)) = span[r] else {
            continue;
        };
        active.retain(|&(e, slot)| {
            if e < start {
                free.push(slot);
                false
            } else {
                true
            }
        });
        // Lowest free slot first, so the result does not depend on hash or pop order.
        free.sort_unstable_by(|a, b| b.cmp(a));
        let slot = free.pop().unwrap_or_else(|| {
            next += 1;
            next - 1
        });
        map[r] = Some(slot);
        active.push((end, slot));
    }
    let nregs = next.max(1);
    let remap = |r: &mut R| {
        if let Some(Some(m)) = map.get(*r as usize) {
            *r = *m;
        }
    };
    for inst in &mut code.insts {
        inst.for_each_reg(remap);
    }
    for r in code.inputs.iter_mut().chain(code.outputs.iter_mut()) {
        remap(r);
    }
    if let Some(r) = code.iter_reg.as_mut() {
        remap(r);
    }
    for (r, _) in code.consts.iter_mut() {
        remap(r);
    }
    let mut is_const = vec![false; nregs as usize];
    for &(r, _) in &code.consts {
        is_const[r as usize] = true;
    }
    code.is_const = is_const;
    code.nregs = nregs;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ir::BinOp;
    use crate::vm::Code;

    fn code(insts: Vec<Inst>, nregs: u32) -> CodeParts {
        CodeParts {
            name: "t".into(),
            insts,
            nregs,
            consts: vec![],
            inputs: vec![0, 1],
            outputs: vec![2],
            is_const: vec![false; nregs as usize],
            inputs_needed: vec![true, true],
            outputs_written: vec![true],
            iter_reg: None,
            locs: vec![soltex_syntax::Span::default()],
            loop_limit: 10,
        }
    }

    fn add(d: R, a: R, b: R) -> Inst {
        Inst::Bin {
            op: BinOp::Add,
            d,
            a,
            b,
        }
    }

    #[test]
    fn a_copy_of_a_fresh_temporary_is_folded_into_its_definition() {
        // t3 := x + y; out := t3; t4 := out + x; out := t4
        let mut c = code(
            vec![
                add(3, 0, 1),
                Inst::Copy { d: 2, a: 3 },
                add(4, 2, 0),
                Inst::Copy { d: 2, a: 4 },
            ],
            5,
        );
        compact(&mut c);
        assert_eq!(c.insts, vec![add(2, 0, 1), add(2, 2, 0)]);
        Code::new(c).unwrap();
    }

    #[test]
    fn copies_that_a_jump_lands_on_or_of_shared_values_stay() {
        // A jump to the copy: the definition may not have run on that path.
        let mut c = code(
            vec![
                Inst::SkipIfNone { mask: 0, to: 2 },
                add(3, 0, 1),
                Inst::Copy { d: 2, a: 3 },
            ],
            4,
        );
        compact(&mut c);
        assert_eq!(c.insts.len(), 3);
        assert!(matches!(c.insts[0], Inst::SkipIfNone { to: 2, .. }));
        // A temporary read again after the copy is not a fresh one.
        let mut c = code(
            vec![add(3, 0, 1), Inst::Copy { d: 2, a: 3 }, add(2, 2, 3)],
            4,
        );
        compact(&mut c);
        assert_eq!(c.insts.len(), 3);
        // Removing a copy renumbers the jumps behind it.
        let mut c = code(
            vec![
                add(3, 0, 1),
                Inst::Copy { d: 2, a: 3 },
                Inst::SkipIfNone { mask: 0, to: 4 },
                add(2, 2, 0),
            ],
            4,
        );
        compact(&mut c);
        assert_eq!(c.insts.len(), 3);
        assert!(matches!(c.insts[1], Inst::SkipIfNone { to: 3, .. }));
        Code::new(c).unwrap();
    }
}
