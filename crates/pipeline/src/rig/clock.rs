//! Which lidar's clock jumped, from the pairs of a rig of three or more.
//!
//! A pair's jump test ([`crate::calibrate`]'s clock-jump stage) sees one clock against the
//! other: it cannot say which of the two was set. In a rig every pair that holds the lidar
//! whose clock jumped shows the jump, and no other pair does; when the pairs that show one are
//! exactly the pairs of one lidar, that lidar is named, with the jump's size as its clock saw
//! it (the pairs' jumps, each turned to that lidar's side, weighted by their variances).

use crate::clock::ClockModel;
use crate::diagnostics::Kind;

/// One pair's shown jump: `(i, j, size_s, variance_s2, at_s)`, j's clock against i's
/// (estimated, or measured where only shown).
type Shown = (usize, usize, f64, f64, f64);

/// The rig's warning when any pair showed a jump: which lidar's clock jumped,
/// or that the pairs do not say. `pairs`: each pair's parent and child (indices into `names`)
/// and its clock model (its jump test, when it ran). `None` when no pair showed one, or with fewer than three
/// lidars (one pair cannot tell its two clocks apart).
pub(crate) fn jump_attribution(
    names: &[String],
    pairs: &[(usize, usize, &ClockModel)],
) -> Option<Kind> {
    let shown: Vec<Shown> = pairs
        .iter()
        .filter_map(|&(i, j, model)| {
            let jump = model.jump.as_ref().filter(|j| j.finding.shown())?;
            let size = if jump.finding.estimated() {
                jump.size_s
            } else {
                jump.measured_s
            };
            Some((i, j, size, model.jump_variance_s2()?, jump.at_s))
        })
        .collect();
    let tested: Vec<(usize, usize)> = pairs
        .iter()
        .filter(|p| p.2.jump.is_some())
        .map(|p| (p.0, p.1))
        .collect();
    attribute(names, &tested, &shown)
}

fn attribute(names: &[String], tested: &[(usize, usize)], shown: &[Shown]) -> Option<Kind> {
    if names.len() < 3 || shown.is_empty() {
        return None;
    }
    let pair_name = |i: usize, j: usize| format!("({}, {})", names[i], names[j]);
    let listed = shown
        .iter()
        .map(|s| pair_name(s.0, s.1))
        .collect::<Vec<_>>()
        .join(", ");
    // The lidar in every shown pair, whose every tested pair showed it.
    let culprit = (0..names.len()).find(|&x| {
        let holds = |i: usize, j: usize| i == x || j == x;
        shown.iter().all(|s| holds(s.0, s.1))
            && tested
                .iter()
                .filter(|t| holds(t.0, t.1))
                .all(|t| shown.iter().any(|s| (s.0, s.1) == *t))
            && tested.iter().filter(|t| holds(t.0, t.1)).count() >= 2
    });
    let Some(x) = culprit else {
        return Some(Kind::ClockJumpNotAttributed { pairs: listed });
    };
    // Each pair's jump is j's clock against i's: turned to x's side.
    let (mut sum, mut weight, mut at) = (0.0, 0.0, 0.0);
    for &(i, _, size, var, at_s) in shown {
        let w = 1.0 / var.max(1e-30);
        sum += w * if i == x { -size } else { size };
        weight += w;
        at += w * at_s;
    }
    let clean: Vec<String> = tested
        .iter()
        .filter(|t| t.0 != x && t.1 != x)
        .map(|t| pair_name(t.0, t.1))
        .collect();
    Some(Kind::ClockJumpOf {
        lidar: names[x].clone(),
        size_ms: sum / weight * 1e3,
        std_ms: weight.recip().sqrt() * 1e3,
        at_s: at / weight,
        pairs: listed,
        clean: clean.join(", "),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Vec<String> {
        ["a", "b", "c"].iter().map(|s| s.to_string()).collect()
    }

    const ALL: [(usize, usize); 3] = [(0, 1), (0, 2), (1, 2)];

    #[test]
    fn the_lidar_in_every_pair_that_shows_a_jump_is_named_with_its_own_sign() {
        // b jumped +20 ms: (a, b) sees b +20, (b, c) sees c -20 against b.
        let shown = [(0, 1, 0.020, 1e-6, 30.0), (1, 2, -0.020, 1e-6, 30.2)];
        let Some(Kind::ClockJumpOf {
            lidar,
            size_ms,
            std_ms,
            at_s,
            clean,
            ..
        }) = attribute(&names(), &ALL, &shown)
        else {
            panic!("b is named")
        };
        assert_eq!((lidar.as_str(), clean.as_str()), ("b", "(a, c)"));
        assert!((size_ms - 20.0).abs() < 1e-9, "{size_ms}");
        assert!((std_ms - 0.5f64.sqrt()).abs() < 1e-9, "{std_ms}");
        assert!((at_s - 30.1).abs() < 1e-9, "{at_s}");
    }

    #[test]
    fn the_reference_can_be_the_one_that_jumped() {
        // a jumped +5 ms: b and c are each seen -5 against a.
        let shown = [(0, 1, -0.005, 1e-6, 10.0), (0, 2, -0.005, 1e-6, 10.0)];
        let Some(Kind::ClockJumpOf { lidar, size_ms, .. }) = attribute(&names(), &ALL, &shown)
        else {
            panic!("a is named")
        };
        assert_eq!(lidar, "a");
        assert!((size_ms - 5.0).abs() < 1e-9, "{size_ms}");
    }

    #[test]
    fn pairs_that_are_not_one_lidars_say_so() {
        // Only (a, b) shows it: a or b; (b, c) missed it.
        let one = attribute(&names(), &ALL, &[(0, 1, 0.02, 1e-6, 30.0)]);
        assert!(
            matches!(one, Some(Kind::ClockJumpNotAttributed { .. })),
            "{one:?}"
        );
        // All three: two clocks were set.
        let all = [
            (0, 1, 0.02, 1e-6, 30.0),
            (0, 2, 0.01, 1e-6, 40.0),
            (1, 2, -0.01, 1e-6, 35.0),
        ];
        let three = attribute(&names(), &ALL, &all);
        assert!(
            matches!(three, Some(Kind::ClockJumpNotAttributed { .. })),
            "{three:?}"
        );
    }

    #[test]
    fn no_jump_or_two_lidars_say_nothing() {
        assert!(attribute(&names(), &ALL, &[]).is_none());
        let two = vec!["a".to_string(), "b".to_string()];
        assert!(attribute(&two, &[(0, 1)], &[(0, 1, 0.02, 1e-6, 3.0)]).is_none());
    }
}
