//! The words for a clock model: what the decision found and what the user should do about it.
//! Every clock warning of a pair is written here, from the model alone.

use super::jump::MAX_JUMP_ROUNDS;
use super::rate::{MAX_RATE_ROUNDS, NOTED_SCATTER};
use crate::clock::{ClockModel, Finding, Unresolved};

/// The warnings `model` earns, in order: the jump's, the scatter's, the rate's.
pub(crate) fn clock_warnings(model: &ClockModel) -> Vec<String> {
    let mut out = Vec::new();
    if let Some(w) = jump_warning(model) {
        out.push(w);
    }
    let Some(r) = &model.rate else {
        return out;
    };
    if let Some(w) = r
        .scatter
        .filter(|w| !r.given_jump && w.factor > NOTED_SCATTER)
    {
        out.push(format!("the clock offset measured in {} windows of the recording, each on its own, scatters {:.1} times (in standard deviations) what the motion noise explains: its uncertainty (and the clock rate's) is raised to match. Likely causes: odometry errors correlated in time beyond their covariance, or an offset that wanders (a clock stamping on a loaded host)", w.windows, w.ratio.sqrt()));
    }
    let std = model.rate_variance().unwrap_or(0.0).max(0.0).sqrt();
    match r.finding {
        Finding::Estimated if !r.given_jump => out.push(format!("b's clock runs {:+.1} ± {:.1} ppm against a's: its offset moves by {:+.2} ms over the {:.0} s of the motion pairs. The rate was estimated with the offset, which is stated at {:.3} s (a's clock), the pairs' middle; the robot files carry that one offset, right only near that time: discipline the two clocks to each other (PTP, chrony) or stamp both on one clock", r.rate * 1e6, std * 1e6, r.rate * r.span_s * 1e3, r.span_s, r.reference_s)),
        Finding::Unresolved(Unresolved::Unsettled) => out.push(format!("the clock rate test shows b's clock {:+.1} ± {:.1} ppm against a's, but the rate's estimate did not settle in {MAX_RATE_ROUNDS} rounds: the offset is stated as one constant, and may be wrong towards the ends of the recording", r.measured * 1e6, std * 1e6)),
        _ => {}
    }
    out
}

/// The jump's warning: estimated (with or without a rate), or shown and why not estimated.
fn jump_warning(model: &ClockModel) -> Option<String> {
    let j = model.jump.as_ref()?;
    let std_ms = model.jump_variance_s2().unwrap_or(0.0).max(0.0).sqrt() * 1e3;
    let spread_ms = j.spread_s2.max(0.0).sqrt() * 1e3;
    let (lo, hi) = j.at_range_s;
    let one_constant = format!("neither is estimated, and the offset is stated as one constant, its uncertainty raised by the change's spread over the recording ({spread_ms:.2} ms)");
    Some(match j.finding {
        Finding::NotShown | Finding::Alike => return None,
        Finding::Unresolved(Unresolved::JumpOrRate { jump_z, line_z, given_other }) => {
            let given = given_other.map_or(String::new(), |(gj, gr)| format!("; each given the other, {:.1} and {:.1}", gj.abs(), gr.abs()));
            format!("b's clock offset changes during the recording, but the data do not say whether b's clock jumped (by {:+.2} ± {std_ms:.2} ms, at {:.2} s on a's clock at the likeliest) or runs at a rate ({:.1} and {:.1} standard deviations{given}): {one_constant}. Discipline the two clocks to each other (PTP, chrony) and do not let a time service step them while recording", j.measured_s * 1e3, j.at_s, jump_z.abs(), line_z.abs())
        }
        Finding::Unresolved(Unresolved::Unplaced) => format!("b's clock offset changes during the recording: a jump of {:+.2} ± {std_ms:.2} ms explains it better than a clock rate, but the data do not say when (anywhere between {lo:.2} and {hi:.2} s, a's clock): {one_constant}. A clock set during the recording (NTP or chrony stepping it) does this: set the clocks before recording", j.measured_s * 1e3),
        Finding::Unresolved(_) => format!("b's clock seems to jump by {:+.2} ± {std_ms:.2} ms against a's at {:.2} s (a's clock), but the jump's estimate did not settle in {MAX_JUMP_ROUNDS} rounds: neither it nor a clock rate is estimated, and the offset is stated as one constant, its uncertainty raised by the change's spread over the recording ({spread_ms:.2} ms)", j.measured_s * 1e3, j.at_s),
        Finding::Estimated => {
            let place = format!("at {:.2} s (a's clock; the data place it between {lo:.2} and {hi:.2} s)", j.at_s);
            let size_ms = j.size_s * 1e3;
            match model.rate.as_ref().filter(|r| r.given_jump) {
                None => format!("b's clock jumped by {size_ms:+.2} ± {std_ms:.2} ms against a's {place}: a clock set during the recording (NTP or chrony stepping it, a new PTP master). The jump was estimated with the offset, which is stated after it; the robot files carry that offset. Set the clocks before recording, or let the time service slew rather than step them"),
                Some(r) => {
                    let rate_std = model.rate_variance().unwrap_or(0.0).max(0.0).sqrt();
                    if r.finding.estimated() {
                        format!("b's clock runs {:+.1} ± {:.1} ppm against a's and jumped by {size_ms:+.2} ± {std_ms:.2} ms {place}: a clock of its own, set during the recording (NTP or chrony stepping it). Both were estimated with the offset, which is stated after the jump at {:.3} s (a's clock), the pairs' middle; the robot files carry that one offset, right only near that time: discipline the two clocks to each other (PTP, chrony) before recording", r.rate * 1e6, rate_std * 1e6, r.reference_s)
                    } else {
                        format!("b's clock jumped by {size_ms:+.2} ± {std_ms:.2} ms against a's {place}: a clock set during the recording (NTP or chrony stepping it, a new PTP master). The jump was estimated with the offset, which is stated after it, and with a clock rate, which the data do not tell from 0 ({:+.1} ± {:.1} ppm) but which the jump's and the offset's uncertainties hold; the robot files carry that offset. Set the clocks before recording, or let the time service slew rather than step them", r.measured * 1e6, rate_std * 1e6)
                    }
                }
            }
        }
    })
}
