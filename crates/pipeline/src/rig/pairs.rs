//! Every lidar against the reference, and with three or more lidars every other pair: each
//! pair's clock and extrinsic ([`calibrate_pair`]), and what the joint estimate reads of them.

use super::joint::{joint_estimate, JointEstimate, Mat7, Measurement};
use super::PairOutcome;
use crate::calibrate::{calibrate_pair, overlap_only, PairCalibration, Track};
use crate::config::Config;
use crate::diagnostics::{Diagnostics, Kind};
use crate::error::PipelineError;
use crate::progress::Progress;
use lidarcal_core::FramePair;
use lidarcal_handeye::{HandEyeError, Prior};
use std::time::Instant;

/// Every pair's prior (`[i][j]`: j in i), when one is known.
pub(crate) type Priors = Vec<Vec<Option<Prior>>>;

/// The pairs to calibrate: every lidar against the reference (0), then, with three or more,
/// every other pair.
fn order(n: usize) -> Vec<(usize, usize)> {
    let mut order: Vec<(usize, usize)> = (1..n).map(|k| (0, k)).collect();
    if n >= 3 {
        order.extend((1..n).flat_map(|i| (i + 1..n).map(move |j| (i, j))));
    }
    order
}

/// Calibrate every pair of [`order`]; each pair's warnings are relayed with the pair's names.
/// A pair whose motion does not rotate, of two lidars with scans (`scanned`) while the map
/// refinement is on and the reference travelled [`MIN_TRAVEL_M`], is left to the overlap ([`crate::calibrate::overlap_only`]) with a
/// warning, instead of refused.
pub(crate) fn calibrate_pairs(
    (names, tracks, priors, scanned): (&[String], &[Track], &Priors, &[bool]),
    config: &Config,
    progress: &mut dyn Progress,
    diagnostics: &mut Diagnostics,
    timings: &mut Vec<(String, f64)>,
) -> Result<Vec<PairOutcome>, PipelineError> {
    let mut pairwise = Vec::new();
    for (i, j) in order(names.len()) {
        let stage = format!(
            "time alignment and hand-eye of {} against {}",
            names[j], names[i]
        );
        progress.start(&stage, 0);
        let start = Instant::now();
        let frames = FramePair::new(&names[i], &names[j]);
        let calibration = match calibrate_pair(
            &tracks[i],
            &tracks[j],
            &frames,
            priors[i][j].as_ref(),
            config,
        ) {
            Ok(c) => c,
            Err(PipelineError::HandEye(e @ HandEyeError::TooFewInformativePairs { .. }))
                if config.refine.enabled
                    && scanned[i]
                    && scanned[j]
                    && travelled_m(&tracks[i]) >= MIN_TRAVEL_M =>
            {
                diagnostics.push(
                    1,
                    Kind::MotionLeavesAllToOverlap {
                        lidar: names[j].clone(),
                        reference: names[i].clone(),
                        why: e.to_string(),
                    },
                );
                overlap_only(&frames, priors[i][j].as_ref(), config, &e.to_string())
            }
            Err(e) => return Err(pair_error(e, &tracks[i], &tracks[j], diagnostics)),
        };
        let seconds = start.elapsed().as_secs_f64();
        progress.finish(&stage, seconds);
        timings.push((stage, seconds));
        for w in calibration.diagnostics.iter() {
            diagnostics.relay(w, format!("{} against {}", names[j], names[i]));
        }
        pairwise.push(PairOutcome { i, j, calibration });
    }
    Ok(pairwise)
}

/// A pair whose motion does not rotate is left to the overlap only where the reference
/// travelled this far [m]: a drive. A rig that stood still is a snapshot's case (its
/// uncertainty comes from the spread of several scenes, which one place cannot give).
const MIN_TRAVEL_M: f64 = 1.0;

/// The length of the path `track` travelled [m].
fn travelled_m(track: &Track) -> f64 {
    track
        .trajectory
        .poses
        .windows(2)
        .map(|w| {
            (w[1].world_from_sensor.translation.vector - w[0].world_from_sensor.translation.vector)
                .norm()
        })
        .sum()
}

/// A pair's error with both tracks named and what reading them found; a rig that stood still
/// is pointed to `lidarcal snapshot`.
fn pair_error(e: PipelineError, a: &Track, b: &Track, diagnostics: &Diagnostics) -> PipelineError {
    // No pair turned at all: the rig stood still, which a snapshot calibrates.
    let parked = matches!(
        &e,
        PipelineError::HandEye(lidarcal_handeye::HandEyeError::TooFewInformativePairs {
            informative: 0,
            ..
        })
    );
    PipelineError::Input(format!(
        "calibrating {} against {}: {e}{}{}",
        b.origin,
        a.origin,
        if parked {
            " (a rig that stood still is calibrated from one scan per lidar: lidarcal snapshot, when the lidars see common surfaces)"
        } else {
            ""
        },
        diagnostics.as_clause("reading the lidars")
    ))
}

/// The joint estimate of `n` lidars from every pair.
pub(crate) fn joint_of(n: usize, pairwise: &[PairOutcome]) -> Result<JointEstimate, PipelineError> {
    let ms: Vec<Measurement> = pairwise
        .iter()
        .map(|p| measurement(p.i, p.j, &p.calibration))
        .collect();
    joint_estimate(n, &ms).map_err(|e| PipelineError::Input(format!("joint estimate: {e}")))
}

/// A solved offset's variance when it was given (not estimated): tiny, so that the joint
/// estimate keeps it, but positive, so that the 7x7 covariance can be inverted [s^2].
const GIVEN_OFFSET_VARIANCE_S2: f64 = 1e-14;

/// The 7x7 covariance of a pair's extrinsic and offset, a given offset's variance raised to
/// [`GIVEN_OFFSET_VARIANCE_S2`].
pub(crate) fn offset_joint(c: &PairCalibration) -> Mat7 {
    let mut m = c.time.joint_covariance(&c.solution.covariance);
    m[(6, 6)] = m[(6, 6)].max(GIVEN_OFFSET_VARIANCE_S2);
    m
}

fn measurement(i: usize, j: usize, c: &PairCalibration) -> Measurement {
    Measurement {
        i,
        j,
        i_from_j: c.solution.a_from_b,
        offset_s: c.time.offset_s,
        covariance: offset_joint(c),
        held: held_directions(c),
    }
}

/// The directions a pair held: the complement of the hand-eye's observable basis, and the
/// clock offset when it was not determined.
fn held_directions(c: &PairCalibration) -> Vec<nalgebra::SVector<f64, 7>> {
    let basis = &c.solution.observability.observable_basis;
    let mut out = Vec::new();
    let observed = if basis.ncols() == 0 {
        nalgebra::Matrix6::zeros()
    } else {
        let b = nalgebra::DMatrix::from(basis.clone());
        let p = &b * b.transpose();
        nalgebra::Matrix6::from_fn(|r, k| p[(r, k)])
    };
    let eig = nalgebra::SymmetricEigen::new(nalgebra::Matrix6::identity() - observed);
    for (k, v) in eig.eigenvalues.iter().enumerate() {
        if *v > 0.5 {
            let d = eig.eigenvectors.column(k);
            out.push(nalgebra::SVector::<f64, 7>::from_fn(|r, _| {
                if r < 6 {
                    d[r]
                } else {
                    0.0
                }
            }));
        }
    }
    if matches!(c.time.status, crate::clock::TimeStatus::Unobservable { .. }) {
        out.push(nalgebra::SVector::<f64, 7>::from_fn(|r, _| {
            if r == 6 {
                1.0
            } else {
                0.0
            }
        }));
    }
    out
}
