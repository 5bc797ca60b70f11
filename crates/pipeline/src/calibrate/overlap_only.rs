//! A pair whose motion does not rotate: the motion determines no part of the extrinsic and
//! nothing of the clock, so the pair's answer is left wholly to the lidars' overlap (the map
//! refinement, which then starts from its global search).
//!
//! A car driving straight out of its depot turns by less than a tenth of a degree between
//! poses; the hand-eye stage rightly refuses to estimate from it. Where both lidars' scans are
//! at hand and the map refinement is on, `calibrate` carries on with this answer instead of
//! stopping: every direction held at the prior (or identity) with the unknown variance, the
//! clock offset at `association.time_offset_s`, NOT determined; what the map determines leaves
//! those lists, and what it does not stays NOT determined.

use super::interval::ChosenInterval;
use super::PairCalibration;
use crate::clock::{ClockModel, TimeStatus};
use crate::config::Config;
use crate::diagnostics::Diagnostics;
use lidarcal_core::{Extrinsic, FramePair, Mat6, Pose, Vec6, UNKNOWN_VARIANCE};
use lidarcal_handeye::noise::NoiseModel;
use lidarcal_handeye::observability::{Direction, ObservabilityReport};
use lidarcal_handeye::solve::{HandEyeSolution, Prior};

/// The pair's answer when its motion does not rotate: `why` is the hand-eye stage's refusal.
pub fn overlap_only(
    frames: &FramePair,
    prior: Option<&Prior>,
    config: &Config,
    why: &str,
) -> PairCalibration {
    let a_from_b = prior.map_or_else(Pose::identity, |p| p.a_from_b);
    let extrinsic = Extrinsic {
        frames: frames.clone(),
        parent_from_child: a_from_b,
        covariance: Mat6::identity() * UNKNOWN_VARIANCE,
        time_offset_s: 0.0,
    };
    let reason = format!("the motion does not rotate ({why})");
    let unobservable = (0..6)
        .map(|i| {
            let direction = Vec6::from_fn(|r, _| if r == i { 1.0 } else { 0.0 });
            let in_parent = extrinsic.direction_in_parent(&direction);
            let axis = ["x", "y", "z"][i % 3];
            let label = if i < 3 {
                format!("translation along {axis} of {}", frames.parent)
            } else {
                format!("rotation about {axis} of {}", frames.parent)
            };
            Direction {
                direction,
                in_parent,
                label,
                reason: reason.clone(),
                std: f64::INFINITY,
                follows_rotation: false,
            }
        })
        .collect();
    let solution = HandEyeSolution {
        a_from_b,
        initial_a_from_b: a_from_b,
        covariance: Mat6::identity() * UNKNOWN_VARIANCE,
        observable_covariance: Mat6::zeros(),
        observability: ObservabilityReport {
            unobservable,
            information_eigenvalues: [0.0; 6],
            observable_basis: nalgebra::DMatrix::zeros(6, 0),
        },
        counts: Default::default(),
        loop_initial: Default::default(),
        loop_final: Default::default(),
        noise: NoiseModel::Isotropic {
            rot_std_rad: 0.0,
            trans_std_m: 0.0,
        },
        correlation_inflation: 1.0,
        inliers: Vec::new(),
        converged: false,
        frames: frames.clone(),
        split: None,
    };
    let time = ClockModel::offset_only(
        config.association.time_offset_s,
        UNKNOWN_VARIANCE,
        Vec6::zeros(),
        TimeStatus::Unobservable {
            reason: format!(
                "{reason}: no angular speeds to correlate; held at association.time_offset_s = {} s",
                config.association.time_offset_s
            ),
        },
        None,
    );
    PairCalibration {
        solution,
        time,
        pairs: 0,
        motion_pairs: Vec::new(),
        pair_interval: ChosenInterval {
            seconds: 0.0,
            reason: Some("no motion pairs rotate: the extrinsic is left to the overlap".into()),
        },
        diagnostics: Diagnostics::default(),
    }
}
