//! Association in time and covariance compounding.

use lidarcal_core::trajectory::StampedPose;
use lidarcal_core::{se3, Mat6, Trajectory, Vec6};
use lidarcal_sync::{
    associate, motion_pairs, thin, AssociationParams, AutoSeconds, CovarianceTable, Matching,
    StepErrors, SyncError,
};

fn traj(times: &[f64]) -> Trajectory {
    Trajectory {
        poses: times
            .iter()
            .map(|&t| StampedPose {
                t_s: t,
                world_from_sensor: se3::exp(&Vec6::new(t, 0.5 * t, 0.0, 0.1 * t, 0.0, 0.3 * t)),
            })
            .collect(),
    }
}

#[test]
fn nearest_stamps_only_when_asked_and_the_tolerance_never_changes_the_method() {
    let a = traj(&[0.0, 1.0, 2.0, 3.0]);
    let b = traj(&[0.0005, 1.0, 1.9995, 3.0]);
    let nearest = AssociationParams {
        matching: Matching::Nearest,
        ..Default::default()
    };
    let r = associate(&a, &b, &nearest).unwrap();
    assert_eq!((r.matched.len(), r.interpolated, r.unmatched), (4, 0, 0));
    // The default interpolates (equal stamps give b's own pose), whatever the tolerance: 0.0
    // is before b's first stamp, 2.0 lies between 1.9995 and 3.0.
    for max_dt_s in [1e-3, 0.02, 1.0] {
        let p = AssociationParams {
            max_dt_s: AutoSeconds::Seconds(max_dt_s),
            max_gap_s: AutoSeconds::Seconds(2.0),
            ..Default::default()
        };
        let r = associate(&a, &b, &p).unwrap();
        assert_eq!(
            (r.matched.len(), r.interpolated, r.unmatched),
            (3, 1, 1),
            "{max_dt_s}"
        );
    }
}

#[test]
fn a_pose_of_b_used_twice_by_nearest_matching_is_counted() {
    let a = traj(&[0.0, 0.1, 0.2, 0.3, 0.4]);
    let b = traj(&[0.0, 0.2, 0.4]);
    let nearest = AssociationParams {
        matching: Matching::Nearest,
        max_dt_s: AutoSeconds::Seconds(0.11),
        ..Default::default()
    };
    let r = associate(&a, &b, &nearest).unwrap();
    assert_eq!((r.matched.len(), r.reused), (5, 2));
    let r = associate(&a, &b, &AssociationParams::default()).unwrap();
    assert_eq!((r.matched.len(), r.reused, r.interpolated), (5, 0, 2));
}

#[test]
fn interpolation_between_bracketing_poses() {
    let a = traj(&[0.0, 0.5, 1.0, 5.0]);
    let b = traj(&[0.0, 0.2, 0.4, 0.6, 0.8, 1.0]);
    let r = associate(&a, &b, &AssociationParams::default()).unwrap();
    // 0.5 is interpolated between 0.4 and 0.6; 5.0 is outside b's span.
    assert_eq!((r.matched.len(), r.interpolated, r.unmatched), (3, 1, 1));
    let mid = r.matched[1].world_from_b;
    let expected = se3::interpolate(
        &b.poses[2].world_from_sensor,
        &b.poses[3].world_from_sensor,
        0.5,
    );
    assert!((mid.translation.vector - expected.translation.vector).norm() < 1e-12);
}

#[test]
fn clock_offset_shifts_b() {
    let a = traj(&[0.0, 1.0, 2.0]);
    let b = traj(&[10.0, 11.0, 12.0]);
    assert!(matches!(
        associate(&a, &b, &AssociationParams::default()),
        Err(SyncError::NoOverlap { .. })
    ));
    let p = AssociationParams {
        time_offset_s: 10.0,
        ..Default::default()
    };
    assert_eq!(associate(&a, &b, &p).unwrap().matched.len(), 3);
}

#[test]
fn empty_and_single_match_are_errors() {
    let a = traj(&[0.0, 1.0]);
    assert!(matches!(
        associate(&a, &Trajectory::default(), &AssociationParams::default()),
        Err(SyncError::Empty("b"))
    ));
    let b = traj(&[1.0]);
    assert!(matches!(
        associate(&a, &b, &AssociationParams::default()),
        Err(SyncError::TooFewMatches { .. })
    ));
}

#[test]
fn covariances_compound_over_skipped_poses() {
    let a = traj(&[0.0, 1.0, 2.0]);
    let s1 = Mat6::from_diagonal(&Vec6::new(1e-4, 2e-4, 3e-4, 1e-6, 2e-6, 3e-6));
    let s2 = s1 * 2.0;
    let (table, missing) =
        CovarianceTable::from_stamped(&a, &[(1.0, s1), (2.0, s2)], 1e-6, StepErrors::Independent);
    assert_eq!(missing, 0);
    // b has only the first and last stamps: the motion spans both steps of a.
    let b = traj(&[0.0, 2.0]);
    let assoc = associate(&b, &a, &AssociationParams::default()).unwrap();
    let pairs = motion_pairs(&assoc, (&b, None), (&a, Some(&table)));
    assert_eq!(pairs.len(), 1);
    let m2 = a.poses[1].world_from_sensor.inverse() * a.poses[2].world_from_sensor;
    let ad = se3::adjoint(&m2.inverse());
    let expected = ad * s1 * ad.transpose() + s2;
    assert!((pairs[0].b_covariance.unwrap() - expected).norm() < 1e-12 * expected.norm());
}

#[test]
fn thinning_spaces_the_pairs_and_compounds_their_covariances() {
    let times: Vec<f64> = (0..51).map(|k| k as f64 * 0.02).collect();
    let a = traj(&times);
    let s1 = Mat6::identity() * 1e-6;
    let rows: Vec<(f64, Mat6)> = times.iter().skip(1).map(|t| (*t, s1)).collect();
    let (table, _) = CovarianceTable::from_stamped(&a, &rows, 1e-6, StepErrors::Independent);
    let mut assoc = associate(&a, &a, &AssociationParams::default()).unwrap();
    thin(&mut assoc, 0.2);
    assert_eq!(assoc.matched.len(), 6);
    let pairs = motion_pairs(&assoc, (&a, Some(&table)), (&a, Some(&table)));
    assert_eq!(pairs.len(), 5);
    assert!((pairs[0].t1_s - pairs[0].t0_s - 0.2).abs() < 1e-9);
    // Ten steps compounded: roughly ten times one step's variance.
    let tr = pairs[0].a_covariance.unwrap().trace() / s1.trace();
    assert!((8.0..14.0).contains(&tr), "{tr}");
    let mut all = associate(&a, &a, &AssociationParams::default()).unwrap();
    thin(&mut all, 0.0);
    assert_eq!(all.matched.len(), 51);
}

#[test]
fn sliding_pairs_start_at_every_pose_and_map_anchored_covariances_do_not_grow_but_carry_the_drift()
{
    use lidarcal_sync::motion_pairs_spanning;
    let times: Vec<f64> = (0..51).map(|k| k as f64 * 0.02).collect();
    let a = traj(&times);
    let s1 = Mat6::identity() * 1e-6;
    let rows: Vec<(f64, Mat6)> = times.iter().skip(1).map(|t| (*t, s1)).collect();
    let (mut table, _) = CovarianceTable::from_stamped(&a, &rows, 1e-6, StepErrors::Independent);
    let assoc = associate(&a, &a, &AssociationParams::default()).unwrap();
    let pairs = motion_pairs_spanning(&assoc, (&a, Some(&table)), (&a, None), 0.2);
    // One pair from each of the 41 poses that have a pose 0.2 s (10 steps) later.
    assert_eq!(pairs.len(), 41);
    assert!(pairs.iter().all(|p| (p.t1_s - p.t0_s - 0.2).abs() < 1e-9));
    assert!(pairs.iter().all(|p| p.b_covariance.is_none()));
    let compounded = pairs[0].a_covariance.unwrap().trace() / s1.trace();
    // Independent steps: the covariance is the compounded one, with no separate drift.
    assert!(pairs.iter().all(|p| p.a_drift_covariance.is_none()));
    table.model = StepErrors::MapAnchored;
    let anchored_pairs = motion_pairs_spanning(&assoc, (&a, Some(&table)), (&a, None), 0.2);
    let anchored = anchored_pairs[0].a_covariance.unwrap().trace() / s1.trace();
    assert!((8.0..14.0).contains(&compounded), "{compounded}");
    // Two end poses' jitter, each half a step's variance: about one step, however long.
    assert!((0.8..1.3).contains(&anchored), "{anchored}");
    // The drift's shape is the compounded covariance, for the hand-eye to size.
    for (m, i) in anchored_pairs.iter().zip(&pairs) {
        assert!((m.a_drift_covariance.unwrap() - i.a_covariance.unwrap()).norm() < 1e-15);
        assert!(m.b_drift_covariance.is_none());
    }
    // Consecutive pairs are single steps under either model.
    let single = motion_pairs_spanning(&assoc, (&a, Some(&table)), (&a, None), 0.0);
    assert_eq!(single.len(), 50);
    assert!((single[3].a_covariance.unwrap() - s1).norm() < 1e-12);
}

/// The default tolerances are in b's sample periods: keyframes every half second, moved off
/// a's stamps by a clock offset, interpolate across one period (a 10 Hz gap of 0.25 s would
/// match none), but not across a missing keyframe and a half.
#[test]
fn the_default_gap_follows_the_sample_period() {
    let stamps: Vec<f64> = (0..20).map(|k| 0.5 * k as f64).collect();
    let a = traj(&stamps);
    let mut sparse = stamps.clone();
    sparse.retain(|&t| t != 5.0 && t != 5.5);
    let b = traj(&sparse);
    let shifted = AssociationParams {
        time_offset_s: 0.003,
        ..Default::default()
    };
    let r = associate(&a, &b, &shifted).unwrap();
    assert_eq!(r.tolerances.max_gap_s, 1.25);
    // 9.5 falls off b's end; 4.5..6.0 lies in the 1.5 s gap of b.
    assert_eq!((r.matched.len(), r.unmatched), (16, 4));
    let ten_hz = AssociationParams {
        max_gap_s: AutoSeconds::Seconds(0.25),
        ..shifted
    };
    assert!(associate(&a, &b, &ten_hz).is_err());
}
