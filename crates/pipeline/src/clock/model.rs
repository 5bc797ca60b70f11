//! b's clock against a's as one model: its terms (an offset; a rate about a reference time; a
//! jump at a time), their values, one covariance over the clock's estimated terms and the
//! extrinsic, and what each test found.
//!
//! A stamp `t` of b was taken, on a's clock, at
//! `t - d - r (t - d - t_ref) + (s if before the jump)`: `d` the offset (after the jump, at
//! `t_ref`), `r` the rate, `s` the jump's size.

use lidarcal_core::{Mat6, Vec6};
use lidarcal_sync::OffsetEstimate;
use nalgebra::{DMatrix, Matrix6xX, SMatrix};

/// How the offset was settled.
#[derive(Clone, Debug, PartialEq)]
pub enum TimeStatus {
    /// Given (`time.estimate = false`): not estimated.
    Given,
    /// Estimated jointly with the extrinsic.
    Estimated {
        /// Rounds run.
        rounds: usize,
        /// The last step was below `time.tolerance_s`.
        converged: bool,
    },
    /// The data do not determine it: held where `reason` says.
    Unobservable {
        /// Why, and where it is held.
        reason: String,
    },
}

/// A term of the clock model.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Term {
    /// The offset `d` [s].
    Offset,
    /// The rate `r` [s/s].
    Rate,
    /// The jump's size `s` [s].
    Jump,
}

/// What the data say of a term beyond the offset (a rate, a jump).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Finding {
    /// Tested: the data do not show it.
    NotShown,
    /// The data show it, but it is not estimated, for the reason given.
    Unresolved(Unresolved),
    /// Shown and estimated: a term of the model.
    Estimated,
    /// A rate estimated with a jump that the data do not tell from 0: it is a term of the
    /// model (its uncertainty is in the offset's, the jump's and the extrinsic's), its value 0.
    Alike,
}

/// Why a term the data show is not estimated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Unresolved {
    /// A jump and a rate explain the change about as well: `jump_z` and `line_z` are their
    /// statistics, `given_other` the two given each other when that test ran.
    JumpOrRate {
        /// The jump's statistic at its likeliest time.
        jump_z: f64,
        /// The line's (the rate's) statistic.
        line_z: f64,
        /// Each given the other: (jump, rate).
        given_other: Option<(f64, f64)>,
    },
    /// A jump the data do not place in time (its range touches most of the pairs).
    Unplaced,
    /// Its estimate did not settle within its rounds.
    Unsettled,
    /// A jump shown but not estimated keeps the rate from being estimated.
    BesideJump,
}

impl Finding {
    /// A term of the model (estimated, or alike with a jump).
    pub fn in_model(&self) -> bool {
        matches!(self, Finding::Estimated | Finding::Alike)
    }

    /// Shown and estimated.
    pub fn estimated(&self) -> bool {
        matches!(self, Finding::Estimated)
    }

    /// The data show it (estimated or not).
    pub fn shown(&self) -> bool {
        matches!(self, Finding::Estimated | Finding::Unresolved(_))
    }
}

/// The offset measured in windows of the recording, each on its own, against the model.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WindowScatter {
    /// Windows that determined the offset.
    pub windows: usize,
    /// Their chi-square about the model over its degrees of freedom (1 where the motion
    /// noise explains the scatter).
    pub ratio: f64,
    /// The factor the clock's variances were raised by: the ratio, at least 1.
    pub factor: f64,
}

/// The rate term and its test.
#[derive(Clone, Debug, PartialEq)]
pub struct ClockRate {
    /// `r` (0 unless estimated) [s/s].
    pub rate: f64,
    /// The rate the test measured [s/s].
    pub measured: f64,
    /// The test's variance [(s/s)^2].
    pub test_variance: f64,
    /// `t_ref`, a's clock [s].
    pub reference_s: f64,
    /// How long the motion pairs span, `t_ref` their middle [s].
    pub span_s: f64,
    /// What the test found.
    pub finding: Finding,
    /// Tested and estimated together with a jump (the three terms at once), shown or not.
    pub given_jump: bool,
    /// How the windows' offsets scattered about the line (the clock's variances are raised by
    /// its factor); `None`: too few windows determine the offset.
    pub scatter: Option<WindowScatter>,
}

/// The jump term and its test: b's stamps before `at_s` (a's clock) carry the offset
/// `d - size_s`, those after it `d`.
#[derive(Clone, Debug, PartialEq)]
pub struct ClockJump {
    /// How far b's clock jumped ahead (0 unless estimated) [s].
    pub size_s: f64,
    /// The jump the test measured at its likeliest time [s].
    pub measured_s: f64,
    /// The test's variance there [s^2].
    pub test_variance_s2: f64,
    /// The likeliest time of the jump, a's clock [s].
    pub at_s: f64,
    /// The times the data do not tell from `at_s` (the jump's fit within 16 in chi-square of
    /// the best, the scatter's factor applied), a's clock [s].
    pub at_range_s: (f64, f64),
    /// What the test found.
    pub finding: Finding,
    /// For a jump shown but not estimated: the variance its spread over the pairs added to the
    /// offset's (one constant offset for a clock that changed) [s^2]; 0 otherwise.
    pub spread_s2: f64,
}

/// The covariance of the clock's estimated terms (the offset first) with each other and with
/// the extrinsic's right perturbation (x y z rx ry rz). The extrinsic's own block is the
/// hand-eye solution's; with it this is the joint covariance of the extrinsic and the clock.
#[derive(Clone, Debug, PartialEq)]
pub struct ClockCovariance {
    terms: Vec<Term>,
    clock: DMatrix<f64>,
    cross: Matrix6xX<f64>,
}

impl ClockCovariance {
    /// The offset alone: its variance [s^2] and its covariance with the extrinsic.
    pub fn offset(variance_s2: f64, cross: Vec6) -> Self {
        Self {
            terms: vec![Term::Offset],
            clock: DMatrix::from_element(1, 1, variance_s2),
            cross: Matrix6xX::from_columns(&[cross]),
        }
    }

    /// The terms `terms` (the offset first) from a Gauss-Newton system's covariance `cov` and
    /// cross-covariance `cross` (in that order), both raised by `factor`.
    pub fn of_system(
        terms: &[Term],
        cov: &DMatrix<f64>,
        cross: &Matrix6xX<f64>,
        factor: f64,
    ) -> Self {
        debug_assert_eq!(terms.first(), Some(&Term::Offset));
        Self {
            terms: terms.to_vec(),
            clock: cov * factor,
            cross: cross * factor,
        }
    }

    fn index(&self, term: Term) -> Option<usize> {
        self.terms.iter().position(|&t| t == term)
    }

    /// The estimated terms, the offset first.
    pub fn terms(&self) -> &[Term] {
        &self.terms
    }

    /// A term's variance, when it is estimated.
    pub fn variance(&self, term: Term) -> Option<f64> {
        self.index(term).map(|i| self.clock[(i, i)])
    }

    /// The covariance of two estimated terms (0 when either is not).
    pub fn between(&self, a: Term, b: Term) -> f64 {
        match (self.index(a), self.index(b)) {
            (Some(i), Some(j)) => self.clock[(i, j)],
            _ => 0.0,
        }
    }

    /// A term's covariance with the extrinsic (zero when it is not estimated).
    pub fn cross(&self, term: Term) -> Vec6 {
        self.index(term)
            .map_or_else(Vec6::zeros, |i| self.cross.column(i).into_owned())
    }

    /// The offset's variance [s^2].
    pub fn offset_variance(&self) -> f64 {
        self.clock[(0, 0)]
    }

    /// Set the offset's variance and its covariance with the extrinsic (a fused estimate's),
    /// the other terms' as they are.
    pub fn set_offset(&mut self, variance_s2: f64, cross: Vec6) {
        self.clock[(0, 0)] = variance_s2;
        self.cross.set_column(0, &cross);
    }

    /// Raise the offset's variance and its covariance with the extrinsic by `factor`, but for
    /// `kept_s2` of the variance (what is not motion noise).
    pub fn raise_offset(&mut self, factor: f64, kept_s2: f64) {
        let kept = kept_s2.min(self.clock[(0, 0)]);
        self.clock[(0, 0)] = (self.clock[(0, 0)] - kept) * factor + kept;
        self.cross.column_mut(0).scale_mut(factor);
    }

    /// Add `variance_s2` to the offset's variance.
    pub fn add_offset_variance(&mut self, variance_s2: f64) {
        self.clock[(0, 0)] += variance_s2;
    }

    /// What the clock's uncertainty adds to the extrinsic's covariance given the clock (the
    /// marginal is the conditional plus this): `C V^-1 C^T`, `C` the cross-covariance and `V`
    /// the clock's, over the terms with a positive variance (nothing when the offset's is not).
    pub fn extrinsic_increase(&self) -> Mat6 {
        if !(self.clock[(0, 0)] > 0.0) {
            return Mat6::zeros();
        }
        let kept: Vec<usize> = (0..self.terms.len())
            .filter(|&i| i == 0 || self.clock[(i, i)] > 0.0)
            .collect();
        let v = DMatrix::from_fn(kept.len(), kept.len(), |r, c| {
            self.clock[(kept[r], kept[c])]
        });
        let cols: Vec<Vec6> = kept
            .iter()
            .map(|&i| self.cross.column(i).into_owned())
            .collect();
        let c = Matrix6xX::from_columns(&cols);
        v.try_inverse()
            .map_or_else(Mat6::zeros, |inv| &c * inv * c.transpose())
    }

    /// The 7x7 covariance of (x y z rx ry rz d) given the extrinsic's 6x6 (marginal) one.
    pub fn with_extrinsic(&self, extrinsic: &Mat6) -> SMatrix<f64, 7, 7> {
        let mut m = SMatrix::<f64, 7, 7>::zeros();
        m.fixed_view_mut::<6, 6>(0, 0).copy_from(extrinsic);
        let cross = self.cross(Term::Offset);
        m.fixed_view_mut::<6, 1>(0, 6).copy_from(&cross);
        m.fixed_view_mut::<1, 6>(6, 0).copy_from(&cross.transpose());
        m[(6, 6)] = self.offset_variance();
        m
    }
}

/// What was found about b's clock against a's.
#[derive(Clone, Debug, PartialEq)]
pub struct ClockModel {
    /// `d`: b's stamp `t` was taken at `t - d` on a's clock [s] (at the rate's reference time
    /// with a rate; after the jump with a jump).
    pub offset_s: f64,
    /// How the offset was settled.
    pub status: TimeStatus,
    /// The coarse search's result, when it ran.
    pub coarse: Option<OffsetEstimate>,
    /// The rate term, when it was tested.
    pub rate: Option<ClockRate>,
    /// The jump term, when it was tested.
    pub jump: Option<ClockJump>,
    /// The covariance of the estimated terms, with the extrinsic's ([`UNKNOWN_VARIANCE`] for
    /// the offset when nothing determines it; 0 when given).
    ///
    /// [`UNKNOWN_VARIANCE`]: lidarcal_core::UNKNOWN_VARIANCE
    pub covariance: ClockCovariance,
}

impl ClockModel {
    /// A given offset.
    pub fn given(offset_s: f64) -> Self {
        Self::offset_only(offset_s, 0.0, Vec6::zeros(), TimeStatus::Given, None)
    }

    /// One constant offset, its variance and its covariance with the extrinsic.
    pub fn offset_only(
        offset_s: f64,
        variance_s2: f64,
        cross: Vec6,
        status: TimeStatus,
        coarse: Option<OffsetEstimate>,
    ) -> Self {
        Self {
            offset_s,
            status,
            coarse,
            rate: None,
            jump: None,
            covariance: ClockCovariance::offset(variance_s2, cross),
        }
    }

    /// The offset's variance [s^2].
    pub fn variance_s2(&self) -> f64 {
        self.covariance.offset_variance()
    }

    /// The offset's standard deviation [s].
    pub fn std_s(&self) -> f64 {
        self.variance_s2().max(0.0).sqrt()
    }

    /// The rate's variance: the model's when it is a term of it, else its test's.
    pub fn rate_variance(&self) -> Option<f64> {
        let r = self.rate.as_ref()?;
        Some(
            self.covariance
                .variance(Term::Rate)
                .unwrap_or(r.test_variance),
        )
    }

    /// The jump's variance: the model's when it is a term of it, else its test's.
    pub fn jump_variance_s2(&self) -> Option<f64> {
        let j = self.jump.as_ref()?;
        Some(
            self.covariance
                .variance(Term::Jump)
                .unwrap_or(j.test_variance_s2),
        )
    }

    /// An estimated rate.
    pub fn estimated_rate(&self) -> Option<&ClockRate> {
        self.rate.as_ref().filter(|r| r.finding.estimated())
    }

    /// An estimated jump.
    pub fn estimated_jump(&self) -> Option<&ClockJump> {
        self.jump.as_ref().filter(|j| j.finding.estimated())
    }

    /// A jump the data show but that is not estimated (it keeps a rate from being estimated).
    pub fn unresolved_jump(&self) -> bool {
        self.jump
            .as_ref()
            .is_some_and(|j| j.finding.shown() && !j.finding.estimated())
    }

    /// What the clock's uncertainty adds to the extrinsic's covariance given the clock.
    pub fn extrinsic_increase(&self) -> Mat6 {
        self.covariance.extrinsic_increase()
    }

    /// The 7x7 covariance of (x y z rx ry rz d) given the extrinsic's 6x6 (marginal) one.
    pub fn joint_covariance(&self, extrinsic: &Mat6) -> SMatrix<f64, 7, 7> {
        self.covariance.with_extrinsic(extrinsic)
    }

    /// Set the offset and its part of the covariance from a 7x7 over (extrinsic, offset).
    pub fn set_offset_from(&mut self, offset_s: f64, joint: &SMatrix<f64, 7, 7>) {
        self.offset_s = offset_s;
        self.covariance
            .set_offset(joint[(6, 6)], Vec6::from_fn(|r, _| joint[(r, 6)]));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_increase_is_the_schur_complement_over_the_estimated_terms() {
        let cov = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 2.0]);
        let c0 = Vec6::new(1.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        let c1 = Vec6::new(0.0, 1.0, 0.0, 0.0, 0.0, 0.0);
        let cross = Matrix6xX::from_columns(&[c0, c1]);
        let m = ClockCovariance::of_system(&[Term::Offset, Term::Rate], &cov, &cross, 1.0);
        let inc = m.extrinsic_increase();
        let inv = cov.try_inverse().unwrap();
        assert!((inc[(0, 0)] - inv[(0, 0)]).abs() < 1e-15);
        assert!((inc[(0, 1)] - inv[(0, 1)]).abs() < 1e-15);
        assert!((inc[(1, 1)] - inv[(1, 1)]).abs() < 1e-15);
        assert_eq!(m.between(Term::Offset, Term::Jump), 0.0);
        // The offset alone: c c^T / v; a given offset adds nothing.
        let o = ClockCovariance::offset(2.0, c0);
        assert!((o.extrinsic_increase()[(0, 0)] - 0.5).abs() < 1e-15);
        assert_eq!(ClockModel::given(0.1).extrinsic_increase(), Mat6::zeros());
    }

    #[test]
    fn raising_the_offset_keeps_what_is_not_motion_noise() {
        let mut o = ClockCovariance::offset(3.0, Vec6::repeat(1.0));
        o.raise_offset(2.0, 1.0);
        assert_eq!(o.offset_variance(), 5.0);
        assert_eq!(o.cross(Term::Offset), Vec6::repeat(2.0));
    }
}
