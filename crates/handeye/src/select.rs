//! Which motion pairs enter the estimate: the seed's covariance test (`r_i`: reject a pair
//! when its motion covariance is too large) and the informativeness test (a pair must rotate
//! for its axis to mean anything, and must move at all to carry information).

use crate::params::HandEyeParams;
use crate::residual::PairData;
use lidarcal_core::Mat6;

/// The outcome of [`select_pairs`] (indices into the pair list).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Selection {
    /// Pairs whose motions both rotate at least `min_rotation_deg`: closed forms and
    /// consensus use these.
    pub rotating: Vec<usize>,
    /// Pairs the maximum-likelihood refinement uses: rotating, or translating at least
    /// `min_translation_m` (they still constrain the rotation through the translation).
    pub usable: Vec<usize>,
    /// Pairs rejected by the covariance test.
    pub rejected_by_covariance: usize,
    /// Pairs with non-finite motion or covariance values.
    pub non_finite: usize,
}

fn too_uncertain(cov: &Option<Mat6>, max_trans_var: f64, max_rot_var: f64) -> bool {
    cov.is_some_and(|c| {
        let t = c[(0, 0)].max(c[(1, 1)]).max(c[(2, 2)]);
        let r = c[(3, 3)].max(c[(4, 4)]).max(c[(5, 5)]);
        t > max_trans_var || r > max_rot_var
    })
}

fn finite(p: &PairData) -> bool {
    let ok = |c: &Option<Mat6>| c.is_none_or(|m| m.iter().all(|v| v.is_finite()));
    p.ra.iter()
        .chain(p.rb.iter())
        .chain(p.ta.iter())
        .chain(p.tb.iter())
        .all(|v| v.is_finite())
        && ok(&p.cov_a)
        && ok(&p.cov_b)
}

/// Classify every pair.
pub fn select_pairs(pairs: &[PairData], params: &HandEyeParams) -> Selection {
    let max_trans_var = params.max_translation_std_m.powi(2);
    let max_rot_var = params.max_rotation_std_deg.to_radians().powi(2);
    let min_rot = params.min_rotation_deg.to_radians();
    let mut sel = Selection::default();
    for (i, p) in pairs.iter().enumerate() {
        if !finite(p) {
            sel.non_finite += 1;
            continue;
        }
        if too_uncertain(&p.cov_a, max_trans_var, max_rot_var)
            || too_uncertain(&p.cov_b, max_trans_var, max_rot_var)
        {
            sel.rejected_by_covariance += 1;
            continue;
        }
        let rotating = p.angle_a().min(p.angle_b()) >= min_rot;
        if rotating {
            sel.rotating.push(i);
        }
        if rotating || p.ta.norm().min(p.tb.norm()) >= params.min_translation_m {
            sel.usable.push(i);
        }
    }
    sel
}
