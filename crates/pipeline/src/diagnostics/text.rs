//! The words of every warning and notice: the one place where a [`Kind`] becomes a sentence.
//! Each names its subject, says what was done, and, for a warning, what to do.

use super::kind::{Gap, Kind};

impl Kind {
    /// The sentence for `count` items (poses, scans, points, pairs; 1 for a single fact).
    pub fn text(&self, n: usize) -> String {
        match self {
            Kind::Reader { text } => text.clone(),
            Kind::DamagedPartWay { error, kept, what } => format!("{error}: using the {kept} {what} before it"),
            Kind::Undecodable { source, what, first } => format!("{source}: {n} messages {what} skipped (first: {first})"),
            Kind::StampsOutOfOrder { source } => format!("{source}: header stamps are not in file order; scans are taken in stamp order"),
            Kind::RepeatedStamps { source, what } => format!("{source}: {n} {what}"),
            Kind::TrajectoryOrder { source, text } => format!("{source}: {text}"),
            Kind::UnusedStampLines { folder, files } => format!("{folder}: {n} lines of timestamps.txt name no scan file here (the scans, named by their line index, took {files} of its {} lines); check that no scan is missing", files + n),
            Kind::AmbiguousMatches => format!("{n} scans matched the map ambiguously (rival matches or an unfinished iteration beyond doubtful_match_deg): kept out of the map; their motions carry that uncertainty in the covariance file"),
            Kind::HeldToPrediction => format!("{n} scans matched the map weakly along some direction (a corridor along its axis, a floor seen alone): there the motion was held to the constant-velocity prediction, and its covariance says how uncertain that is (odometry.prediction_sigma_m, prediction_sigma_deg)"),
            Kind::TimelessScans => format!("{n} scans carry a per-point time channel that spans no time (every point at one instant): taken as scans without per-point times, not deskewed"),
            Kind::UnrelatedPointTimes { relative_limit_s, absolute_s } => format!("{n} scans carry per-point times neither relative to the scan (under {relative_limit_s} s) nor within {absolute_s} s of its stamp: those poses are stamped at the scan's stamp, not at their sweep's middle"),
            Kind::UnreadableScans { first } => format!("{n} scans could not be read and were skipped (first: {first})"),
            Kind::NonFinitePoints { origin: None } => format!("{n} NaN/inf points dropped"),
            Kind::NonFinitePoints { origin: Some(o) } => format!("{o}: {n} points with NaN or infinite coordinates dropped"),
            Kind::TooFewPoints { first } => format!("{n} scans skipped for too few usable points (first: {first})"),
            Kind::LostTrack { first } => format!("{n} scans skipped: no overlap with the map (first: {first})"),
            Kind::SceneFit { line } => line.clone(),
            Kind::MissingCovarianceRows { origin, motions } => format!("{origin}: {n} of {motions} motions have no covariance row; noise levels will be estimated from the residuals instead"),
            Kind::EdgePosesSkipped { total, gap } | Kind::PosesUnmatched { total, gap } => match gap {
                Gap::Interpolate { max_gap_s } => format!("{n} of {total} poses of a fell outside b's span or in a gap of b longer than {} s and were skipped", short(*max_gap_s)),
                Gap::Nearest { max_dt_s } => format!("{n} of {total} poses of a had no pose of b within {} s and were skipped", short(*max_dt_s)),
            },
            Kind::PosesReused => format!("{n} poses of b were matched to more than one pose of a (nearest-stamp matching, b at a lower rate): the motions that share them are not independent; interpolation (the default matching) avoids it"),
            Kind::Interpolated => format!("{n} poses of b were interpolated on SE(3) to a's stamps"),
            other => other
                .clock_text()
                .or_else(|| other.rig_text(n))
                .unwrap_or_default(),
        }
    }

    /// The clock's and the hand-eye's sentences.
    fn clock_text(&self) -> Option<String> {
        Some(match self {
            Kind::AmbiguousPeaks { a, b, best, runner_up, separate_s, offset_s } => format!("the angular speeds of {a} and {b} correlate almost as well ({runner_up:.3} against {best:.3}) at another peak, more than {separate_s} s from the best: the motion repeats itself, and the offset found ({offset_s:.3} s) may be off by a period; narrow the search (time.max_offset_s) if you know roughly where it is"),
            Kind::WeakCorrelation { a, b, correlation, min, assumed_s } => format!("the angular speeds of {a} and {b} correlate at most {correlation:.2} (below time.min_correlation = {min}) at any clock offset: the coarse search does not determine it; starting from {assumed_s} s (association.time_offset_s)"),
            Kind::CoarseSearchFailed { a, b, error, assumed_s } => format!("clock offset of {b} against {a}: {error}; starting from {assumed_s} s (association.time_offset_s)"),
            Kind::FirstChoiceLost { listed, best_s, first_s } => format!("of the competing clock offsets {listed}, the hand-eye fits {best_s:.4} s best, not the correlation's first choice ({first_s:.4} s)"),
            Kind::OffsetStillMoving { rounds, offset_s } => format!("the clock offset was still moving after {rounds} rounds (time.max_iterations): {offset_s:.4} s is the last value"),
            Kind::OffsetUnmodelled { off_s, correlation, at_assumed, best_s } => format!("the two trajectories' angular speeds line up best with b's stamps {:.0} ms {} a's (correlation {correlation:.2}, against {at_assumed:.2} as associated): a clock offset the association does not model, which biases the extrinsic; give it (association.time_offset_s = {best_s:.4}) or let it be estimated (time.estimate = true)", off_s.abs() * 1e3, if *off_s > 0.0 { "later than" } else { "earlier than" }),
            Kind::OffsetScatter { windows, ratio } => format!("the clock offset measured in {windows} windows of the recording, each on its own, scatters {:.1} times (in standard deviations) what the motion noise explains: its uncertainty (and the clock rate's) is raised to match. Likely causes: odometry errors correlated in time beyond their covariance, or an offset that wanders (a clock stamping on a loaded host)", ratio.sqrt()),
            Kind::ClockRate { ppm, std_ppm, span_s, reference_s } => format!("b's clock runs {ppm:+.1} ± {std_ppm:.1} ppm against a's: its offset moves by {:+.2} ms over the {span_s:.0} s of the motion pairs. The rate was estimated with the offset, which is stated at {reference_s:.3} s (a's clock), the pairs' middle; the robot files carry that one offset, right only near that time: discipline the two clocks to each other (PTP, chrony) or stamp both on one clock", ppm * 1e-6 * span_s * 1e3),
            Kind::ClockRateUnsettled { ppm, std_ppm, rounds } => format!("the clock rate test shows b's clock {ppm:+.1} ± {std_ppm:.1} ppm against a's, but the rate's estimate did not settle in {rounds} rounds: the offset is stated as one constant, and may be wrong towards the ends of the recording"),
            Kind::ClockJump { size_ms, std_ms, at_s, range_s, alike_rate_ppm } => {
                let place = format!("at {at_s:.2} s (a's clock; the data place it between {:.2} and {:.2} s)", range_s.0, range_s.1);
                match alike_rate_ppm {
                    None => format!("b's clock jumped by {size_ms:+.2} ± {std_ms:.2} ms against a's {place}: a clock set during the recording (NTP or chrony stepping it, a new PTP master). The jump was estimated with the offset, which is stated after it; the robot files carry that offset. Set the clocks before recording, or let the time service slew rather than step them"),
                    Some((ppm, std)) => format!("b's clock jumped by {size_ms:+.2} ± {std_ms:.2} ms against a's {place}: a clock set during the recording (NTP or chrony stepping it, a new PTP master). The jump was estimated with the offset, which is stated after it, and with a clock rate, which the data do not tell from 0 ({ppm:+.1} ± {std:.1} ppm) but which the jump's and the offset's uncertainties hold; the robot files carry that offset. Set the clocks before recording, or let the time service slew rather than step them"),
                }
            }
            Kind::ClockRateAndJump { ppm, std_ppm, size_ms, std_ms, at_s, range_s, reference_s } => format!("b's clock runs {ppm:+.1} ± {std_ppm:.1} ppm against a's and jumped by {size_ms:+.2} ± {std_ms:.2} ms at {at_s:.2} s (a's clock; the data place it between {:.2} and {:.2} s): a clock of its own, set during the recording (NTP or chrony stepping it). Both were estimated with the offset, which is stated after the jump at {reference_s:.3} s (a's clock), the pairs' middle; the robot files carry that one offset, right only near that time: discipline the two clocks to each other (PTP, chrony) before recording", range_s.0, range_s.1),
            Kind::ClockChangeUnattributed { measured_ms, std_ms, at_s, jump_z, line_z, given_other, spread_ms } => {
                let given = given_other.map_or(String::new(), |(j, r)| format!("; each given the other, {:.1} and {:.1}", j.abs(), r.abs()));
                format!("b's clock offset changes during the recording, but the data do not say whether b's clock jumped (by {measured_ms:+.2} ± {std_ms:.2} ms, at {at_s:.2} s on a's clock at the likeliest) or runs at a rate ({:.1} and {:.1} standard deviations{given}): neither is estimated, and the offset is stated as one constant, its uncertainty raised by the change's spread over the recording ({spread_ms:.2} ms). Discipline the two clocks to each other (PTP, chrony) and do not let a time service step them while recording", jump_z.abs(), line_z.abs())
            }
            Kind::ClockJumpUnplaced { measured_ms, std_ms, range_s, spread_ms } => format!("b's clock offset changes during the recording: a jump of {measured_ms:+.2} ± {std_ms:.2} ms explains it better than a clock rate, but the data do not say when (anywhere between {:.2} and {:.2} s, a's clock): neither is estimated, and the offset is stated as one constant, its uncertainty raised by the change's spread over the recording ({spread_ms:.2} ms). A clock set during the recording (NTP or chrony stepping it) does this: set the clocks before recording", range_s.0, range_s.1),
            Kind::ClockJumpUnsettled { measured_ms, std_ms, at_s, rounds, spread_ms } => format!("b's clock seems to jump by {measured_ms:+.2} ± {std_ms:.2} ms against a's at {at_s:.2} s (a's clock), but the jump's estimate did not settle in {rounds} rounds: neither it nor a clock rate is estimated, and the offset is stated as one constant, its uncertainty raised by the change's spread over the recording ({spread_ms:.2} ms)"),
            Kind::ClockJumpOf { lidar, size_ms, std_ms, at_s, pairs, clean } => format!("{lidar}'s clock jumped by {size_ms:+.2} ± {std_ms:.2} ms at about {at_s:.2} s against the other lidars' clocks: the pairs {pairs} show it{}", if clean.is_empty() { String::new() } else { format!(", and {clean} does not") }),
            Kind::ClockJumpNotAttributed { pairs } => format!("the pairs {pairs} show a clock jump, but they are not all the pairs of one lidar: which lidar's clock jumped is not told (a jump missed by one pair's test, or two clocks set)"),
            Kind::CovariancesIncomplete => "covariances were given but not for every motion of both sensors (or not positive definite): the noise levels were estimated from the residuals instead".into(),
            Kind::ImplausibleScale { scale, range } => format!("the residuals are {scale:.3}x what the given motion covariances predict (a variance factor outside [{}, {}]): the covariances do not describe these motions; likely causes: the two covariance files swapped, covariances of poses rather than of motions, other units (degrees, millimetres), or the files of different runs", range.0, range.1),
            Kind::HalvesDisagree { split_s, rot_deg, trans_cm, sigmas, mahalanobis_sq, threshold } => format!("the model does not fit: the pairs before and after {split_s:.1} s give extrinsics {rot_deg:.2} deg / {trans_cm:.1} cm apart, {sigmas:.1} times what their noise allows (Mahalanobis distance squared {mahalanobis_sq:.0}, limit {threshold:.1}); likely causes: a mount that moved during the recording, clocks that drift apart, one sensor's odometry drifting, or a trajectory in other frames than assumed (poses of sensor_from_world instead of world_from_sensor, other units). The stated uncertainty includes the difference"),
            Kind::HandEyeIterationLimit { max_iterations } => format!("the hand-eye refinement stopped at its iteration limit (handeye.lm.max_iterations = {max_iterations}) before converging: the estimate is the best found, and its uncertainty may be understated"),
            Kind::StaticTransformPrior { child, parent, from, to, origin } => format!("{child} in {parent}: the static transform {from} <- {to} of {origin} holds the directions the motion cannot determine"),
            _ => return None,
        })
    }

    /// The map refinement's and the snapshot's sentences.
    fn rig_text(&self, n: usize) -> Option<String> {
        Some(match self {
            Kind::RefineScansUnreadable { lidar, reference, first } => format!("map refinement of {lidar} against {reference}: {n} scans could not be read and their keyframes were skipped (first: {first})"),
            Kind::KeyframesUnregistered { lidar, reference, keyframes } => format!("map refinement of {lidar} against {reference}: {n} of {keyframes} keyframes did not register to {reference}'s map and were left out"),
            Kind::RefineSkipped { lidar, reference, error } => format!("map refinement of {lidar} against {reference} skipped: {error}; the extrinsic is the motion estimate alone"),
            Kind::FuseFailed { lidar, reference } => format!("map refinement of {lidar} against {reference}: its covariance could not be fused (not positive definite); the extrinsic is the motion estimate alone"),
            Kind::MapDisagrees { lidar, reference, disagreement, dof, quantile, scale } => format!("map refinement of {lidar} against {reference}: the motion's estimate and the map's disagree (squared Mahalanobis distance {disagreement:.1} over {dof} directions, beyond the chi-square 99% quantile {quantile:.1}); the motion's covariance was scaled by {scale:.2} before fusing, so the result leans on the map (a direct measurement; the motion's systematic errors come from the odometries)"),
            Kind::MapContradicts { lidar, reference, disagreement, dof, used, keyframes } => format!("map refinement of {lidar} against {reference}: the motion's estimate and the map's contradict each other (squared Mahalanobis distance {disagreement:.0} over {dof} directions) and only {used} of {keyframes} keyframes registered: one of them is of another basin (a repeated motion, whose clock offset may be a repeat away, in a repeated scene); neither is trusted, and every part of {lidar} is reported NOT determined: give --max-offset S or the offset if you know it, or record a motion that does not repeat"),
            Kind::MotionLeavesAllToOverlap { lidar, reference, why } => format!("{lidar} against {reference}: the motion determines nothing ({why}); the extrinsic and the clock offset are left to the lidars' overlap (the map refinement), and what it cannot determine is reported NOT determined"),
            Kind::MapSearched { lidar, reference, agree, searched, moved_deg, moved_m, registered } => format!("map refinement of {lidar} against {reference}: the keyframes started from a search over every orientation ({agree} of {searched} searched keyframes agree on it), {moved_deg:.1} deg / {:.1} cm from the motion's answer, from which {} keyframes registered ({} from the search's)", moved_m * 100.0, registered.0, registered.1),
            Kind::MapAmbiguous { lidar, reference, agree, rival, searched, apart_deg, apart_m } => format!("map refinement of {lidar} against {reference}: AMBIGUOUS: of {searched} keyframes searched over every orientation, {agree} agree on the basin kept and {rival} on another {apart_deg:.1} deg / {:.1} cm from it: the overlap cannot tell the two apart (a corridor seen end-on, a symmetric scene); a recording where the lidars see a distinctive place would", apart_m * 100.0),
            Kind::MapDetermined { label, reason, std } => format!("{label}: the motion could not determine it ({reason}); the map refinement did, to {std} (1 sigma)"),
            Kind::SnapshotStampGap { origin, lidar, reference, gap_s } => format!("{origin}: {lidar}'s nearest scan is {gap_s:.2} s from {reference}'s: the rig must stand still between them"),
            Kind::RigMoved { source, cm, deg, seconds } => format!("{source}: the rig moved {cm:.1} cm / {deg:.2} deg in {seconds:.3} s between two of its scans: a snapshot needs it parked, and the lidars' scans of other instants are then apart by the motion (calibrate the recording instead: lidarcal calibrate)"),
            Kind::SceneLeftOut { lidar, scene, why } => format!("scene {scene} left out of {lidar}'s estimate: {why}"),
            Kind::SceneUnmatched { lidar, failure } => format!("{lidar}'s estimate leaves out scene {failure}"),
            Kind::ScenesApart { lidar, cm, deg, limits } => format!("{lidar}: the two scenes' estimates are {cm:.1} cm / {deg:.2} deg apart (limits {} cm, {} deg): one of them may have matched another pose; a third scene would tell which", limits.0, limits.1),
            Kind::CurveMinimumAway { lidar, axis, metric, minimum, three_sigma } => format!("{lidar}: the {metric} curve along {axis} is lowest {minimum} from the result, beyond 3 sigma ({three_sigma}, the result's stated std and the minimum's own together): the map and the result disagree on {axis}; compare the candidates, or record more motion about that axis"),
            Kind::TooFewWindows { lidar, usable, windows } => format!("{lidar}: only {usable} of {windows} windows hold its points beside the others' (its view and theirs hardly overlap there): too few to judge it; its metrics are left out"),
            Kind::MountChanged { lidar, reference, at_s, range_s, moved, sigmas } => format!("{lidar} against {reference}: the mount changed at {at_s:.1} s (between {:.1} and {:.1} s): it {moved}, {sigmas:.1} times what the test of one mount allows; the result is the mount after the change (windows.csv and results.json's mount_change hold the one before); check the bracket, and calibrate again from a recording after it", range_s.0, range_s.1),
            Kind::OffsetChanged { lidar, reference, at_s, size_ms, sigmas } => format!("{lidar} against {reference}: the clock offset changed by {size_ms:+.2} ms at {at_s:.1} s beyond the clock model ({sigmas:.1} times what the test allows): a clock set while recording that the clock's jump test did not place; the result's offset is the whole recording's"),
            Kind::EvaluatedAfterChange { lidar, at_s, from_s } => format!("{lidar}'s mount changed at {at_s:.1} s: the windows and the merged map are taken from {from_s:.1} s on, where the result (the mount after the change) holds; the recording before it is not judged"),
            Kind::WindowsTooShort { lidar, needed_s, recording_s } => format!("{lidar}: the mount over time was not estimated: windows of {needed_s:.0} s are needed to determine what the whole recording does, and the recording spans {recording_s:.0} s (at least two windows are needed); a longer recording, or window.length_s, sets it"),
            Kind::NoUncertaintyStated { lidar, scenes, needed } => format!("{lidar}: no uncertainty is stated: {scenes} scene{} entered the estimate, and {needed} or more measure it by their spread (the match's own covariance is about ten times too small), and with one scene a match in a wrong basin cannot be told from the right one", if *scenes == 1 { "" } else { "s" }),
            _ => return None,
        })
    }
}

/// Seconds with four significant digits and no trailing zeros (a tolerance resolved from a
/// sample period: 1.25 s, not 1.25008225440979 s).
fn short(seconds: f64) -> String {
    if seconds == 0.0 || !seconds.is_finite() {
        return format!("{seconds}");
    }
    let decimals = (3 - seconds.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let text = format!("{seconds:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::diagnostics::Level;

    /// One of every kind, with the subject its sentence must name (a file, a lidar, a number).
    fn every_kind() -> Vec<(Kind, &'static str)> {
        let s = |x: &str| x.to_string();
        let gap = Gap::Interpolate { max_gap_s: 0.25 };
        vec![
            (
                Kind::Reader {
                    text: s("run.bag: damaged at byte 9"),
                },
                "byte 9",
            ),
            (
                Kind::DamagedPartWay {
                    error: s("run.bag: truncated"),
                    kept: 41,
                    what: "poses",
                },
                "41 poses",
            ),
            (
                Kind::Undecodable {
                    source: s("run.bag:/odom"),
                    what: "could not be decoded and were",
                    first: s("message 3"),
                },
                "run.bag:/odom",
            ),
            (
                Kind::StampsOutOfOrder {
                    source: s("run.bag:/points"),
                },
                "/points",
            ),
            (
                Kind::RepeatedStamps {
                    source: s("run.bag:/points"),
                    what: "messages repeat the stamp of the one before and were skipped",
                },
                "/points",
            ),
            (
                Kind::TrajectoryOrder {
                    source: s("run.bag:/odom"),
                    text: s("5 poses out of order"),
                },
                "out of order",
            ),
            (
                Kind::UnusedStampLines {
                    folder: s("scans_a"),
                    files: 10,
                },
                "scans_a",
            ),
            (Kind::AmbiguousMatches, "ambiguously"),
            (Kind::HeldToPrediction, "prediction"),
            (Kind::TimelessScans, "spans no time"),
            (
                Kind::UnrelatedPointTimes {
                    relative_limit_s: 1.0,
                    absolute_s: 2.0,
                },
                "per-point times",
            ),
            (
                Kind::UnreadableScans {
                    first: s("000007.pcd"),
                },
                "000007.pcd",
            ),
            (Kind::NonFinitePoints { origin: None }, "NaN"),
            (
                Kind::NonFinitePoints {
                    origin: Some(s("top.pcd")),
                },
                "top.pcd",
            ),
            (
                Kind::TooFewPoints {
                    first: s("000003.pcd"),
                },
                "000003.pcd",
            ),
            (
                Kind::LostTrack {
                    first: s("000004.pcd"),
                },
                "000004.pcd",
            ),
            (
                Kind::SceneFit {
                    line: s("fitted to a 2.1 m scene"),
                },
                "2.1 m",
            ),
            (
                Kind::MissingCovarianceRows {
                    origin: s("a.cov"),
                    motions: 99,
                },
                "a.cov",
            ),
            (Kind::EdgePosesSkipped { total: 600, gap }, "600"),
            (
                Kind::PosesUnmatched {
                    total: 600,
                    gap: Gap::Nearest { max_dt_s: 0.05 },
                },
                "0.05 s",
            ),
            (Kind::PosesReused, "more than one pose"),
            (Kind::Interpolated, "interpolated"),
            (
                Kind::AmbiguousPeaks {
                    a: s("odometry of a"),
                    b: s("b.tum"),
                    best: 0.9,
                    runner_up: 0.88,
                    separate_s: 0.5,
                    offset_s: 0.037,
                },
                "b.tum",
            ),
            (
                Kind::WeakCorrelation {
                    a: s("a.tum"),
                    b: s("b.tum"),
                    correlation: 0.2,
                    min: 0.5,
                    assumed_s: 0.0,
                },
                "0.20",
            ),
            (
                Kind::CoarseSearchFailed {
                    a: s("a.tum"),
                    b: s("b.tum"),
                    error: s("no overlap"),
                    assumed_s: 0.0,
                },
                "no overlap",
            ),
            (
                Kind::FirstChoiceLost {
                    listed: s("0.0370 s, 33.0 s"),
                    best_s: 0.037,
                    first_s: 33.0,
                },
                "33.0000 s",
            ),
            (
                Kind::OffsetStillMoving {
                    rounds: 20,
                    offset_s: 0.031,
                },
                "20 rounds",
            ),
            (
                Kind::OffsetUnmodelled {
                    off_s: 0.04,
                    correlation: 0.9,
                    at_assumed: 0.6,
                    best_s: 0.04,
                },
                "40 ms later",
            ),
            (
                Kind::OffsetScatter {
                    windows: 6,
                    ratio: 4.0,
                },
                "2.0 times",
            ),
            (
                Kind::ClockRate {
                    ppm: 300.0,
                    std_ppm: 30.0,
                    span_s: 100.0,
                    reference_s: 50.0,
                },
                "+30.00 ms",
            ),
            (
                Kind::ClockRateUnsettled {
                    ppm: 300.0,
                    std_ppm: 30.0,
                    rounds: 8,
                },
                "8 rounds",
            ),
            (
                Kind::ClockJump {
                    size_ms: 20.0,
                    std_ms: 1.0,
                    at_s: 30.0,
                    range_s: (29.0, 31.0),
                    alike_rate_ppm: None,
                },
                "+20.00 ± 1.00 ms",
            ),
            (
                Kind::ClockJump {
                    size_ms: 20.0,
                    std_ms: 1.0,
                    at_s: 30.0,
                    range_s: (29.0, 31.0),
                    alike_rate_ppm: Some((3.0, 40.0)),
                },
                "+3.0 ± 40.0 ppm",
            ),
            (
                Kind::ClockRateAndJump {
                    ppm: 150.0,
                    std_ppm: 20.0,
                    size_ms: 20.0,
                    std_ms: 1.0,
                    at_s: 60.0,
                    range_s: (59.0, 61.0),
                    reference_s: 50.0,
                },
                "+150.0 ± 20.0 ppm",
            ),
            (
                Kind::ClockChangeUnattributed {
                    measured_ms: 5.0,
                    std_ms: 1.2,
                    at_s: 30.0,
                    jump_z: 4.2,
                    line_z: 4.5,
                    given_other: Some((2.0, 2.5)),
                    spread_ms: 2.5,
                },
                "each given the other",
            ),
            (
                Kind::ClockJumpUnplaced {
                    measured_ms: 5.0,
                    std_ms: 1.2,
                    range_s: (10.0, 90.0),
                    spread_ms: 2.5,
                },
                "between 10.00 and 90.00 s",
            ),
            (
                Kind::ClockJumpUnsettled {
                    measured_ms: 5.0,
                    std_ms: 1.2,
                    at_s: 30.0,
                    rounds: 8,
                    spread_ms: 2.5,
                },
                "8 rounds",
            ),
            (
                Kind::ClockJumpOf {
                    lidar: s("lidar_b"),
                    size_ms: 19.57,
                    std_ms: 1.09,
                    at_s: 29.95,
                    pairs: s("(a, b), (b, c)"),
                    clean: s("(a, c)"),
                },
                "and (a, c) does not",
            ),
            (
                Kind::ClockJumpNotAttributed { pairs: s("(a, b)") },
                "(a, b)",
            ),
            (Kind::CovariancesIncomplete, "not for every motion"),
            (
                Kind::ImplausibleScale {
                    scale: 3283.0,
                    range: (0.05, 20.0),
                },
                "3283.000x",
            ),
            (
                Kind::HalvesDisagree {
                    split_s: 30.0,
                    rot_deg: 0.5,
                    trans_cm: 2.0,
                    sigmas: 3.0,
                    mahalanobis_sq: 200.0,
                    threshold: 22.0,
                },
                "30.0 s",
            ),
            (Kind::HandEyeIterationLimit { max_iterations: 60 }, "= 60"),
            (
                Kind::StaticTransformPrior {
                    child: s("rear"),
                    parent: s("front"),
                    from: s("base"),
                    to: s("rear_link"),
                    origin: s("run.bag"),
                },
                "rear_link",
            ),
            (
                Kind::RefineScansUnreadable {
                    lidar: s("b"),
                    reference: s("a"),
                    first: s("000009.pcd"),
                },
                "000009.pcd",
            ),
            (
                Kind::KeyframesUnregistered {
                    lidar: s("b"),
                    reference: s("a"),
                    keyframes: 50,
                },
                "of 50 keyframes",
            ),
            (
                Kind::RefineSkipped {
                    lidar: s("b"),
                    reference: s("a"),
                    error: s("no common time"),
                },
                "no common time",
            ),
            (
                Kind::FuseFailed {
                    lidar: s("b"),
                    reference: s("a"),
                },
                "not positive definite",
            ),
            (
                Kind::MapDisagrees {
                    lidar: s("b"),
                    reference: s("a"),
                    disagreement: 23.8,
                    dof: 7,
                    quantile: 18.5,
                    scale: 3.41,
                },
                "3.41",
            ),
            (
                Kind::MapContradicts {
                    lidar: s("b"),
                    reference: s("a"),
                    disagreement: 441.6,
                    dof: 7,
                    used: 21,
                    keyframes: 50,
                },
                "21 of 50",
            ),
            (
                Kind::MotionLeavesAllToOverlap {
                    lidar: s("b"),
                    reference: s("a"),
                    why: s("only 0 of 58 motion pairs rotate"),
                },
                "overlap",
            ),
            (
                Kind::MapSearched {
                    lidar: s("b"),
                    reference: s("a"),
                    agree: 5,
                    searched: 6,
                    moved_deg: 158.2,
                    moved_m: 0.31,
                    registered: (0, 24),
                },
                "158.2 deg",
            ),
            (
                Kind::MapAmbiguous {
                    lidar: s("b"),
                    reference: s("a"),
                    agree: 3,
                    rival: 3,
                    searched: 6,
                    apart_deg: 180.0,
                    apart_m: 0.02,
                },
                "AMBIGUOUS",
            ),
            (
                Kind::MapDetermined {
                    label: s("z"),
                    reason: s("planar motion"),
                    std: s("2.1 mm"),
                },
                "2.1 mm",
            ),
            (
                Kind::SnapshotStampGap {
                    origin: s("run.bag:/left"),
                    lidar: s("left"),
                    reference: s("top"),
                    gap_s: 0.5,
                },
                "0.50 s",
            ),
            (
                Kind::RigMoved {
                    source: s("run.bag:/top"),
                    cm: 3.0,
                    deg: 0.5,
                    seconds: 0.1,
                },
                "3.0 cm",
            ),
            (
                Kind::SceneLeftOut {
                    lidar: s("left"),
                    scene: s("0002"),
                    why: s("ambiguous"),
                },
                "0002",
            ),
            (
                Kind::SceneUnmatched {
                    lidar: s("left"),
                    failure: s("0003: no orientation"),
                },
                "0003",
            ),
            (
                Kind::ScenesApart {
                    lidar: s("left"),
                    cm: 12.0,
                    deg: 0.3,
                    limits: (10.0, 1.0),
                },
                "12.0 cm",
            ),
            (
                Kind::NoUncertaintyStated {
                    lidar: s("left"),
                    scenes: 1,
                    needed: 3,
                },
                "1 scene entered",
            ),
            (
                Kind::CurveMinimumAway {
                    lidar: s("lidar_b"),
                    axis: s("z"),
                    metric: s("point-to-plane"),
                    minimum: s("+1.8 cm"),
                    three_sigma: s("0.3 cm"),
                },
                "+1.8 cm",
            ),
            (
                Kind::TooFewWindows {
                    lidar: s("lidar_c"),
                    usable: 2,
                    windows: 20,
                },
                "2 of 20",
            ),
            (
                Kind::MountChanged {
                    lidar: s("lidar_c"),
                    reference: s("lidar_a"),
                    at_s: 55.2,
                    range_s: (54.0, 56.5),
                    moved: s("turned 0.98 deg"),
                    sigmas: 12.0,
                },
                "changed at 55.2 s",
            ),
            (
                Kind::OffsetChanged {
                    lidar: s("lidar_b"),
                    reference: s("lidar_a"),
                    at_s: 40.0,
                    size_ms: 5.0,
                    sigmas: 3.0,
                },
                "+5.00 ms",
            ),
            (
                Kind::WindowsTooShort {
                    lidar: s("lidar_b"),
                    needed_s: 30.0,
                    recording_s: 40.0,
                },
                "windows of 30 s",
            ),
            (
                Kind::EvaluatedAfterChange {
                    lidar: s("lidar_c"),
                    at_s: 29.5,
                    from_s: 31.0,
                },
                "from 31.0 s on",
            ),
        ]
    }

    /// Every variant, so that a new kind cannot be added without its sample above.
    fn variant(k: &Kind) -> usize {
        match k {
            Kind::Reader { .. } => 0,
            Kind::DamagedPartWay { .. } => 1,
            Kind::Undecodable { .. } => 2,
            Kind::StampsOutOfOrder { .. } => 3,
            Kind::RepeatedStamps { .. } => 4,
            Kind::TrajectoryOrder { .. } => 5,
            Kind::UnusedStampLines { .. } => 6,
            Kind::AmbiguousMatches => 7,
            Kind::HeldToPrediction => 8,
            Kind::TimelessScans => 9,
            Kind::UnrelatedPointTimes { .. } => 10,
            Kind::UnreadableScans { .. } => 11,
            Kind::NonFinitePoints { .. } => 12,
            Kind::TooFewPoints { .. } => 13,
            Kind::LostTrack { .. } => 14,
            Kind::SceneFit { .. } => 15,
            Kind::MissingCovarianceRows { .. } => 16,
            Kind::EdgePosesSkipped { .. } => 17,
            Kind::PosesUnmatched { .. } => 18,
            Kind::PosesReused => 19,
            Kind::Interpolated => 20,
            Kind::AmbiguousPeaks { .. } => 21,
            Kind::WeakCorrelation { .. } => 22,
            Kind::CoarseSearchFailed { .. } => 23,
            Kind::FirstChoiceLost { .. } => 24,
            Kind::OffsetStillMoving { .. } => 25,
            Kind::OffsetUnmodelled { .. } => 26,
            Kind::OffsetScatter { .. } => 27,
            Kind::ClockRate { .. } => 28,
            Kind::ClockRateUnsettled { .. } => 29,
            Kind::ClockJump { .. } => 30,
            Kind::ClockRateAndJump { .. } => 31,
            Kind::ClockChangeUnattributed { .. } => 32,
            Kind::ClockJumpUnplaced { .. } => 33,
            Kind::ClockJumpUnsettled { .. } => 34,
            Kind::ClockJumpOf { .. } => 35,
            Kind::ClockJumpNotAttributed { .. } => 36,
            Kind::CovariancesIncomplete => 37,
            Kind::ImplausibleScale { .. } => 38,
            Kind::HalvesDisagree { .. } => 39,
            Kind::HandEyeIterationLimit { .. } => 40,
            Kind::StaticTransformPrior { .. } => 41,
            Kind::RefineScansUnreadable { .. } => 42,
            Kind::KeyframesUnregistered { .. } => 43,
            Kind::RefineSkipped { .. } => 44,
            Kind::FuseFailed { .. } => 45,
            Kind::MapDisagrees { .. } => 46,
            Kind::MapContradicts { .. } => 47,
            Kind::MotionLeavesAllToOverlap { .. } => 48,
            Kind::MapSearched { .. } => 49,
            Kind::MapAmbiguous { .. } => 50,
            Kind::MapDetermined { .. } => 51,
            Kind::SnapshotStampGap { .. } => 52,
            Kind::RigMoved { .. } => 53,
            Kind::SceneLeftOut { .. } => 54,
            Kind::SceneUnmatched { .. } => 55,
            Kind::ScenesApart { .. } => 56,
            Kind::NoUncertaintyStated { .. } => 57,
            Kind::CurveMinimumAway { .. } => 58,
            Kind::TooFewWindows { .. } => 59,
            Kind::MountChanged { .. } => 60,
            Kind::OffsetChanged { .. } => 61,
            Kind::WindowsTooShort { .. } => 62,
            Kind::EvaluatedAfterChange { .. } => 63,
        }
    }

    #[test]
    fn every_kind_has_words_that_name_its_subject() {
        let kinds = every_kind();
        let covered: std::collections::BTreeSet<usize> =
            kinds.iter().map(|k| variant(&k.0)).collect();
        assert_eq!(covered.len(), 64, "a kind without a sample: {covered:?}");
        for (kind, subject) in &kinds {
            let text = kind.text(7);
            assert!(
                text.contains(subject),
                "{kind:?}: {text:?} does not name {subject:?}"
            );
            assert!(!text.contains("{") && !text.ends_with(' '), "{text:?}");
        }
    }

    #[test]
    fn counted_kinds_state_their_count_and_matters_of_course_are_notices() {
        for k in [
            Kind::AmbiguousMatches,
            Kind::HeldToPrediction,
            Kind::TimelessScans,
            Kind::Interpolated,
            Kind::PosesReused,
        ] {
            assert!(k.text(17).starts_with("17 "), "{}", k.text(17));
        }
        let notices: Vec<Kind> = every_kind()
            .into_iter()
            .map(|k| k.0)
            .filter(|k| k.level() == Level::Notice)
            .collect();
        assert_eq!(notices.len(), 7, "{notices:?}");
        assert!(notices.iter().all(|k| matches!(
            k,
            Kind::AmbiguousMatches
                | Kind::HeldToPrediction
                | Kind::TimelessScans
                | Kind::SceneFit { .. }
                | Kind::EdgePosesSkipped { .. }
                | Kind::Interpolated
                | Kind::WindowsTooShort { .. }
        )));
        // A pose or two of a at the edges is a notice; a gap is a warning.
        let gap = Gap::Interpolate { max_gap_s: 0.25 };
        assert_eq!(
            Kind::PosesUnmatched { total: 10, gap }.level(),
            Level::Warning
        );
    }

    #[test]
    fn a_relayed_warning_names_its_scopes_outermost_first() {
        let mut inner = crate::Diagnostics::default();
        inner.push(3, Kind::NonFinitePoints { origin: None });
        let mut lidar = crate::Diagnostics::default();
        lidar.relay(&inner.warnings[0], "lidar 'front'".into());
        let mut rig = crate::Diagnostics::default();
        rig.relay(&lidar.warnings[0], "rear against front".into());
        assert_eq!(
            rig.warnings[0].message(),
            "rear against front: lidar 'front': 3 NaN/inf points dropped"
        );
        assert_eq!(
            rig.kinds().next(),
            Some(&Kind::NonFinitePoints { origin: None })
        );
    }
}
