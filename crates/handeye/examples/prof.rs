//! Timing of the stages on 10k pairs (development aid).
use lidarcal_core::FramePair;
use lidarcal_handeye::residual::PairData;
use lidarcal_handeye::{calibrate, HandEyeParams};
use lidarcal_sim::{make_case, smooth_trajectory, CaseParams, MotionProfile};
fn main() {
    let traj = smooth_trajectory(MotionProfile::Smooth6Dof, 10_001, 5.0, 0.0);
    let case = make_case(
        &traj,
        &CaseParams {
            outlier_fraction: 0.05,
            ..Default::default()
        },
    );
    let data: Vec<PairData> = case.pairs.iter().map(PairData::new).collect();
    let idx: Vec<usize> = (0..data.len()).collect();
    let t = std::time::Instant::now();
    let x0 =
        lidarcal_handeye::consensus::consensus(&data, &idx, &idx, &Default::default()).unwrap();
    eprintln!(
        "consensus {:?} err {:?}",
        t.elapsed(),
        lidarcal_core::se3::log(&(CaseParams::default().a_from_b.inverse() * x0)).norm()
    );
    for _ in 0..3 {
        let t = std::time::Instant::now();
        let s = calibrate(
            &case.pairs,
            &FramePair::default(),
            None,
            &HandEyeParams::default(),
        )
        .unwrap();
        eprintln!("{:?} {:?}", t.elapsed(), s.counts);
    }
}
