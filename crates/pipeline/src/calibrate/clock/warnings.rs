//! What a clock model earns in warnings: what the decision found and what the user should do
//! about it, from the model alone (the words are the diagnostics' own).

use super::jump::MAX_JUMP_ROUNDS;
use super::rate::{MAX_RATE_ROUNDS, NOTED_SCATTER};
use crate::clock::{ClockModel, Finding, Unresolved};
use crate::diagnostics::Kind;

/// The warnings `model` earns, in order: the jump's, the scatter's, the rate's.
pub(crate) fn clock_warnings(model: &ClockModel) -> Vec<Kind> {
    let mut out: Vec<Kind> = jump_warning(model).into_iter().collect();
    let Some(r) = &model.rate else {
        return out;
    };
    if let Some(w) = r
        .scatter
        .filter(|w| !r.given_jump && w.factor > NOTED_SCATTER)
    {
        out.push(Kind::OffsetScatter {
            windows: w.windows,
            ratio: w.ratio,
        });
    }
    let std_ppm = model.rate_variance().unwrap_or(0.0).max(0.0).sqrt() * 1e6;
    match r.finding {
        Finding::Estimated if !r.given_jump => out.push(Kind::ClockRate {
            ppm: r.rate * 1e6,
            std_ppm,
            span_s: r.span_s,
            reference_s: r.reference_s,
        }),
        Finding::Unresolved(Unresolved::Unsettled) => out.push(Kind::ClockRateUnsettled {
            ppm: r.measured * 1e6,
            std_ppm,
            rounds: MAX_RATE_ROUNDS,
        }),
        _ => {}
    }
    out
}

/// The jump's warning: estimated (with or without a rate), or shown and why not estimated.
fn jump_warning(model: &ClockModel) -> Option<Kind> {
    let j = model.jump.as_ref()?;
    let std_ms = model.jump_variance_s2().unwrap_or(0.0).max(0.0).sqrt() * 1e3;
    let spread_ms = j.spread_s2.max(0.0).sqrt() * 1e3;
    let measured_ms = j.measured_s * 1e3;
    Some(match j.finding {
        Finding::NotShown | Finding::Alike => return None,
        Finding::Unresolved(Unresolved::JumpOrRate {
            jump_z,
            line_z,
            given_other,
        }) => Kind::ClockChangeUnattributed {
            measured_ms,
            std_ms,
            at_s: j.at_s,
            jump_z,
            line_z,
            given_other,
            spread_ms,
        },
        Finding::Unresolved(Unresolved::Unplaced) => Kind::ClockJumpUnplaced {
            measured_ms,
            std_ms,
            range_s: j.at_range_s,
            spread_ms,
        },
        Finding::Unresolved(_) => Kind::ClockJumpUnsettled {
            measured_ms,
            std_ms,
            at_s: j.at_s,
            rounds: MAX_JUMP_ROUNDS,
            spread_ms,
        },
        Finding::Estimated => {
            let rate_std_ppm = model.rate_variance().unwrap_or(0.0).max(0.0).sqrt() * 1e6;
            let size_ms = j.size_s * 1e3;
            match model.rate.as_ref().filter(|r| r.given_jump) {
                Some(r) if r.finding.estimated() => Kind::ClockRateAndJump {
                    ppm: r.rate * 1e6,
                    std_ppm: rate_std_ppm,
                    size_ms,
                    std_ms,
                    at_s: j.at_s,
                    range_s: j.at_range_s,
                    reference_s: r.reference_s,
                },
                with => Kind::ClockJump {
                    size_ms,
                    std_ms,
                    at_s: j.at_s,
                    range_s: j.at_range_s,
                    alike_rate_ppm: with.map(|r| (r.measured * 1e6, rate_std_ppm)),
                },
            }
        }
    })
}
