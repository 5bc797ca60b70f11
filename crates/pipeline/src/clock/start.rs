//! Where the rounds of b's clock offset start: the angular speeds' best lag (the sync stage's
//! coarse search) when it is trusted, else the configured offset; and where an offset the
//! motion does not determine is held.

use super::ClockModel;
use crate::config::Config;
use crate::diagnostics::{Diagnostics, Kind};
use crate::error::PipelineError;
use lidarcal_core::{Trajectory, UNKNOWN_VARIANCE};
use lidarcal_sync::{coarse_offset, OffsetError, OffsetEstimate, OffsetSearch};

/// A trajectory and where it came from (for messages).
#[derive(Clone, Copy)]
pub struct Named<'a> {
    /// The trajectory.
    pub trajectory: &'a Trajectory,
    /// Its origin ("odometry of lidar_a", a file).
    pub origin: &'a str,
}

/// The first offset of the rounds: the coarse one when the angular speeds determine it, else
/// the configured one (with a warning saying why). An error when the two recordings share no
/// time at any offset.
pub fn starting_offset(
    a: Named<'_>,
    b: Named<'_>,
    config: &Config,
    diagnostics: &mut Diagnostics,
) -> Result<(f64, Option<OffsetEstimate>), PipelineError> {
    let assumed = config.association.time_offset_s;
    let t = &config.time;
    let search = OffsetSearch {
        assumed_s: assumed,
        max_offset_s: t.max_offset_s,
        min_overlap_fraction: t.min_overlap_fraction,
    };
    match coarse_offset(a.trajectory, b.trajectory, &search) {
        Ok(e) if e.correlation >= t.min_correlation => {
            if e.runner_up_correlation > e.correlation - AMBIGUOUS_MARGIN {
                let kind = Kind::AmbiguousPeaks {
                    a: a.origin.into(),
                    b: b.origin.into(),
                    best: e.correlation,
                    runner_up: e.runner_up_correlation,
                    separate_s: lidarcal_sync::offset::SEPARATE_PEAK_S,
                    offset_s: e.offset_s,
                };
                diagnostics.push(1, kind);
            }
            Ok((e.offset_s, Some(e)))
        }
        Ok(e) => {
            let kind = Kind::WeakCorrelation {
                a: a.origin.into(),
                b: b.origin.into(),
                correlation: e.correlation,
                min: t.min_correlation,
                assumed_s: assumed,
            };
            diagnostics.push(1, kind);
            Ok((assumed, Some(e)))
        }
        Err(e @ OffsetError::NoOverlap { .. }) => {
            let overlap = spans_overlap(a, b, assumed);
            if overlap {
                diagnostics.push(1, failed(a, b, &e, assumed));
                Ok((assumed, None))
            } else {
                Err(PipelineError::Input(format!("{} and {} have no common time: {e}. Check that they are of the same recording, or give the offset (association.time_offset_s, --time-offset)", a.origin, b.origin)))
            }
        }
        Err(e) => {
            diagnostics.push(1, failed(a, b, &e, assumed));
            Ok((assumed, None))
        }
    }
}

/// The coarse search's failure, the rounds starting from `assumed_s`.
fn failed(a: Named<'_>, b: Named<'_>, e: &OffsetError, assumed_s: f64) -> Kind {
    Kind::CoarseSearchFailed {
        a: a.origin.into(),
        b: b.origin.into(),
        error: e.to_string(),
        assumed_s,
    }
}

/// Two peaks of the correlation closer than this are ambiguous.
pub const AMBIGUOUS_MARGIN: f64 = 0.05;

impl ClockModel {
    /// Whether the coarse search's best peak had a rival nearly as good.
    pub fn ambiguous(coarse: &OffsetEstimate) -> bool {
        coarse.runner_up_correlation > coarse.correlation - AMBIGUOUS_MARGIN
    }
}

fn spans_overlap(a: Named<'_>, b: Named<'_>, d: f64) -> bool {
    match (a.trajectory.span_s(), b.trajectory.span_s()) {
        (Some((a0, a1)), Some((b0, b1))) => b0 - d < a1 && b1 - d > a0,
        _ => false,
    }
}

/// Where an offset the motion does not determine is held, and how well that place is known.
#[derive(Clone, Debug, PartialEq)]
pub struct Anchor {
    /// The offset [s].
    pub offset_s: f64,
    /// Its variance [s^2] ([`UNKNOWN_VARIANCE`] when nothing places it).
    pub variance_s2: f64,
    /// Where that is, in words ("held at ...").
    pub place: String,
}

impl Anchor {
    /// The configured offset, nothing known about it.
    pub fn configured(config: &Config) -> Self {
        Self {
            offset_s: config.association.time_offset_s,
            variance_s2: UNKNOWN_VARIANCE,
            place: format!(
                "held at association.time_offset_s = {} s",
                config.association.time_offset_s
            ),
        }
    }

    /// The coarse search's lag when it is trusted (correlates well, no rival nearly as good),
    /// good to a grid step; else the configured offset.
    pub fn of_coarse(coarse: Option<&OffsetEstimate>, config: &Config) -> Self {
        match coarse
            .filter(|c| c.correlation >= config.time.min_correlation && !ClockModel::ambiguous(c))
        {
            Some(c) => Self {
                offset_s: c.offset_s,
                variance_s2: c.step_s * c.step_s,
                place: format!("held at the angular speeds' best lag, {:.4} s (good to about one sample period, {:.1} ms)", c.offset_s, c.step_s * 1e3),
            },
            None => Self::configured(config),
        }
    }
}
