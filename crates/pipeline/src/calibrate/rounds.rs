//! The rounds of the joint offset-and-extrinsic estimate from one starting offset.

use super::{motion_pairs_of, Track};
use crate::clock::{after_round, step_limit, Anchor, ClockModel, Round};
use crate::config::Config;
use crate::diagnostics::Diagnostics;
use crate::error::PipelineError;
use lidarcal_core::{FramePair, MotionPair};
use lidarcal_handeye::time_offset::offset_step;
use lidarcal_handeye::{calibrate, HandEyeSolution, Prior};
use lidarcal_sync::{AssociationParams, OffsetEstimate};

/// Motion pairs with b's clock offset `d`.
pub(crate) fn pairs_at(
    a: &Track,
    b: &Track,
    d: f64,
    config: &Config,
    diagnostics: &mut Diagnostics,
) -> Result<Vec<MotionPair>, PipelineError> {
    let association = AssociationParams {
        time_offset_s: d,
        ..config.association.clone()
    };
    motion_pairs_of(a, b, &association, &config.pairs, diagnostics)
}

/// What the rounds of the offset estimate work on.
pub(crate) struct Rounds<'a> {
    pub a: &'a Track,
    pub b: &'a Track,
    pub frames: &'a FramePair,
    pub prior: Option<&'a Prior>,
    pub config: &'a Config,
    pub coarse: Option<&'a OffsetEstimate>,
    /// Pairs touching this span of a's clock are left out (the times an estimated clock jump
    /// may be at, where b's stamps may sit on the wrong side of it).
    pub excluded: Option<(f64, f64)>,
}

/// The rounds' result.
pub(crate) struct RoundsOutcome {
    pub solution: HandEyeSolution,
    pub time: ClockModel,
    pub pairs: Vec<MotionPair>,
    pub diagnostics: Diagnostics,
}

impl Rounds<'_> {
    /// `pairs` without those touching the excluded span.
    fn outside_excluded(&self, mut pairs: Vec<MotionPair>) -> Vec<MotionPair> {
        if let Some((lo, hi)) = self.excluded {
            pairs.retain(|p| p.t1_s < lo || p.t0_s > hi);
        }
        pairs
    }

    /// Rounds of (pairs at the offset -> hand-eye -> joint offset step) from `d` until the step
    /// vanishes; an offset the motion does not determine is held at `anchor`.
    pub fn run(&self, mut d: f64, anchor: &Anchor) -> Result<RoundsOutcome, PipelineError> {
        let (a, b, config) = (self.a, self.b, self.config);
        let limit = step_limit(self.coarse);
        let mut round = 0;
        let mut previous = None;
        loop {
            round += 1;
            let mut here = Diagnostics::default();
            let pairs = self.outside_excluded(pairs_at(a, b, d, config, &mut here)?);
            let solution = calibrate(&pairs, self.frames, self.prior, &config.handeye)?;
            let step = offset_step(&pairs, &solution, &config.handeye);
            let decision = after_round(
                d,
                round,
                step.as_ref(),
                previous,
                (anchor, limit),
                self.coarse,
                config,
            );
            match decision {
                Round::Next(next) => {
                    previous = step.as_ref().map(|s| (d, s.delta_s));
                    d = next;
                }
                Round::Done(time) => {
                    return Ok(RoundsOutcome {
                        solution,
                        time,
                        pairs,
                        diagnostics: here,
                    })
                }
                Round::Hold(time) => {
                    let mut here = Diagnostics::default();
                    let pairs =
                        self.outside_excluded(pairs_at(a, b, time.offset_s, config, &mut here)?);
                    let solution = calibrate(&pairs, self.frames, self.prior, &config.handeye)?;
                    return Ok(RoundsOutcome {
                        solution,
                        time,
                        pairs,
                        diagnostics: here,
                    });
                }
            }
        }
    }
}
