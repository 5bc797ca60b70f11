//! Which clock model the data show, fitted through the rounds of the offset estimate.
//!
//! The rounds first fit one constant offset. At that estimate a jump is tested (its likeliest
//! time scanned, see [`jump`]) against a line in time (a rate), each given the other when
//! either shows a change ([`joint`]), and [`jump::rule`] decides: no jump, a change the data
//! do not attribute, a jump the data do not place, or a jump, estimated with the rate when the
//! rate is tested. Then, on b's clock after an estimated jump, the rate is tested and estimated
//! when shown ([`rate`]). Each estimated model is fitted by the same rounds, b's stamps moved
//! onto a's clock by the terms so far ([`terms`]), until the terms' steps vanish. The model
//! found goes to [`warnings`] for the words.

pub(crate) mod joint;
pub(crate) mod jump;
pub(crate) mod rate;
pub(crate) mod terms;
pub(crate) mod warnings;

pub use jump::JUMP_Z;

use crate::calibrate::rounds::{Rounds, RoundsOutcome};
use crate::error::PipelineError;

/// The clock model the data show, from the constant-offset estimate `outcome` of `ctx`.
pub(crate) fn decide(
    ctx: &Rounds<'_>,
    outcome: RoundsOutcome,
) -> Result<RoundsOutcome, PipelineError> {
    let (outcome, b_jumped) = jump::settle(ctx, outcome)?;
    match &b_jumped {
        // Tested and estimated with the jump.
        Some(_) if outcome.time.rate.is_some() => Ok(outcome),
        Some(b) => {
            let excluded = outcome.time.jump.as_ref().map(|j| j.at_range_s);
            rate::settle(
                &Rounds {
                    b,
                    excluded,
                    ..*ctx
                },
                outcome,
            )
        }
        None => rate::settle(ctx, outcome),
    }
}
