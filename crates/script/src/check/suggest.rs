//! "Did you mean": the bounded nearest-name search behind the checker's suggestions.

/// Longest name (in characters) a "did you mean" search compares; a longer one gets none.
pub(super) const MAX_SUGGEST_LEN: usize = 64;

/// The closest of `names` to `key` within a small edit distance (ties: the alphabetically
/// first, so the answer does not depend on a hash map's order). Bounded: a key or candidate
/// longer than [`MAX_SUGGEST_LEN`] is skipped, so is a candidate whose length differs by more
/// than the allowed distance, and the distance is computed in a band of that width with an
/// early exit, so one search costs O(candidates × MAX_SUGGEST_LEN).
pub(super) fn suggest<'n>(key: &str, names: impl Iterator<Item = &'n str>) -> Option<&'n str> {
    if key.len() > 4 * MAX_SUGGEST_LEN {
        return None;
    }
    let key: Vec<char> = key.chars().collect();
    if key.len() > MAX_SUGGEST_LEN {
        return None;
    }
    let limit = if key.len() <= 3 { 1 } else { 2 };
    let mut best: Option<(usize, &str)> = None;
    let mut cand: Vec<char> = Vec::with_capacity(MAX_SUGGEST_LEN);
    for n in names {
        // Bytes bound characters from above: a quick filter before decoding.
        if n.len() + limit < key.len() || n.len() > 4 * (key.len() + limit) {
            continue;
        }
        cand.clear();
        cand.extend(n.chars());
        if cand.len().abs_diff(key.len()) > limit {
            continue;
        }
        let Some(d) = edit_distance_within(&key, &cand, limit) else {
            continue;
        };
        if best.is_none_or(|(bd, bn)| d < bd || (d == bd && n < bn)) {
            best = Some((d, n));
        }
    }
    best.map(|(_, n)| n)
}

/// The Levenshtein distance of `a` and `b` if it is at most `limit` (Ukkonen's band: only
/// cells within `limit` of the diagonal are computed; stops as soon as a row exceeds it).
pub(super) fn edit_distance_within(a: &[char], b: &[char], limit: usize) -> Option<usize> {
    if a.len().abs_diff(b.len()) > limit {
        return None;
    }
    let big = limit + 1;
    let mut prev: Vec<usize> = (0..=b.len()).map(|j| j.min(big)).collect();
    let mut cur = vec![big; b.len() + 1];
    for (i, ca) in a.iter().enumerate() {
        let lo = (i + 1).saturating_sub(limit).max(1);
        let hi = (i + 1 + limit).min(b.len());
        cur.fill(big);
        cur[0] = (i + 1).min(big);
        let mut row_min = cur[0];
        for j in lo..=hi {
            let sub = prev[j - 1] + usize::from(*ca != b[j - 1]);
            let v = sub.min(prev[j] + 1).min(cur[j - 1] + 1).min(big);
            cur[j] = v;
            row_min = row_min.min(v);
        }
        if row_min > limit {
            return None;
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    let d = prev[b.len()];
    (d <= limit).then_some(d)
}

#[cfg(test)]
mod suggest_tests {
    use super::*;

    pub(super) fn full_distance(a: &[char], b: &[char]) -> usize {
        let mut prev: Vec<usize> = (0..=b.len()).collect();
        for (i, ca) in a.iter().enumerate() {
            let mut cur = vec![i + 1; b.len() + 1];
            for (j, cb) in b.iter().enumerate() {
                cur[j + 1] = (prev[j] + usize::from(ca != cb))
                    .min(prev[j + 1] + 1)
                    .min(cur[j] + 1);
            }
            prev = cur;
        }
        prev[b.len()]
    }

    #[test]
    pub(super) fn the_banded_distance_agrees_with_the_full_one_within_its_limit() {
        let words = [
            "",
            "a",
            "ab",
            "ba",
            "abc",
            "acb",
            "vase",
            "vaze",
            "vasee",
            "vas",
            "putcolor",
            "putcolour",
            "putclr",
            "été",
            "ete",
            "xxxxxxxx",
            "xxxxyxxx",
            "kitten",
            "sitting",
        ];
        for a in words {
            for b in words {
                let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
                let d = full_distance(&a, &b);
                for limit in 0..4 {
                    let want = (d <= limit).then_some(d);
                    assert_eq!(
                        edit_distance_within(&a, &b, limit),
                        want,
                        "{a:?} {b:?} {limit}"
                    );
                }
            }
        }
    }

    #[test]
    pub(super) fn suggestions_are_bounded_and_deterministic() {
        let names = ["vasf", "vasd", "putcolor", "zz"];
        // Ties go to the alphabetically first, whatever the order.
        assert_eq!(suggest("vase", names.iter().copied()), Some("vasd"));
        assert_eq!(suggest("vase", names.iter().rev().copied()), Some("vasd"));
        assert_eq!(suggest("putcolr", names.iter().copied()), Some("putcolor"));
        assert_eq!(suggest("qqqqqq", names.iter().copied()), None);
        // A huge key is not compared at all; nor is a huge candidate.
        let huge = "a".repeat(10_000_000);
        assert_eq!(suggest(&huge, [huge.as_str()].into_iter()), None);
        assert_eq!(
            suggest("aaaa", [huge.as_str(), "aaab"].into_iter()),
            Some("aaab")
        );
        let long = "b".repeat(MAX_SUGGEST_LEN + 1);
        assert_eq!(suggest(&long, [long.as_str()].into_iter()), None);
    }
}

#[cfg(test)]
mod suggest_budget_tests {
    #[test]
    pub(super) fn only_errors_that_will_be_shown_get_a_search() {
        let mut src = String::from("var vase: real;\nbegin\n");
        for _ in 0..50 {
            src.push_str("vse := 1;\n");
        }
        src.push_str("end.\n");
        let (file, diags) = soltex_syntax::parse(soltex_syntax::FileId(0), &src);
        assert!(diags.is_empty(), "{diags:?}");
        let (_, diags) = crate::check::check(&[&file]);
        assert_eq!(diags.len(), 50);
        let with =
            |d: &soltex_syntax::Diagnostic| d.notes.iter().any(|n| n.contains("did you mean"));
        let shown = soltex_syntax::diag::MAX_SHOWN;
        assert!(diags[..shown].iter().all(with));
        assert!(!diags[shown..].iter().any(with));
    }
}
