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

use crate::vm::{Code, Inst, R};

/// Calls `f` on every register an instruction mentions.
fn for_each_reg(i: &mut Inst, mut f: impl FnMut(&mut R)) {
    match i {
        Inst::Copy { d, a } | Inst::Un { d, a, .. } => {
            f(d);
            f(a);
        }
        Inst::Bin { d, a, b, .. } => {
            f(d);
            f(a);
            f(b);
        }
        Inst::Tern { d, a, b, c, .. } => {
            f(d);
            f(a);
            f(b);
            f(c);
        }
        Inst::Hasard { d, x, y, z, rep } => {
            f(d);
            f(x);
            f(y);
            f(z);
            f(rep);
        }
        Inst::Noise { d, x, y, z, .. }
        | Inst::Fbm { d, x, y, z, .. }
        | Inst::Turbulence { d, x, y, z, .. } => {
            f(d);
            f(x);
            f(y);
            f(z);
        }
        Inst::Table { d, idx, .. } => {
            f(d);
            f(idx);
        }
        Inst::SkipIfNone { mask, .. } => f(mask),
        Inst::Jump { .. } => {}
        Inst::LoopTest { active, .. } => f(active),
        Inst::CheckNonZero { src, mask, .. } | Inst::CheckNan { src, mask, .. } => {
            f(src);
            if let Some(m) = mask {
                f(m);
            }
        }
    }
}

/// Renumbers `code`'s registers (see the module documentation). The result has the same
/// instructions over fewer registers; `code` must be valid (`Code::validate`).
pub fn compact(code: &mut Code) {
    let n = code.nregs as usize;
    // Live spans (first, last mention); None = never mentioned.
    let mut span: Vec<Option<(usize, usize)>> = vec![None; n];
    for (k, inst) in code.insts.iter_mut().enumerate() {
        for_each_reg(inst, |r| {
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
    for &r in code
        .inputs
        .iter()
        .chain(&code.outputs)
        .chain(&code.iter_reg)
    {
        pin(r, &mut map);
    }
    for &(r, _) in &code.consts {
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
        for_each_reg(inst, remap);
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
