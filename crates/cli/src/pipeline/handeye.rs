//! `lidarcal handeye`: trajectory files -> association -> motion pairs -> hand-eye.

use anyhow::{bail, Context, Result};
use lidarcal_core::{Mat6, MotionPair, Trajectory};
use lidarcal_handeye::{calibrate, HandEyeParams, HandEyeSolution, Prior};
use lidarcal_io::covariance::read_covariances;
use lidarcal_io::{read_trajectory, TrajectoryFormat};
use lidarcal_sync::{
    associate, motion_pairs_spanning, AssociationParams, CovarianceTable, StepErrors,
};
use std::path::{Path, PathBuf};

/// One sensor's input files.
#[derive(Clone, Debug)]
pub struct SensorInput {
    /// Trajectory file.
    pub trajectory: PathBuf,
    /// Format, or `None` to detect.
    pub format: Option<TrajectoryFormat>,
    /// KITTI times file.
    pub times: Option<PathBuf>,
    /// Motion covariance file.
    pub covariance: Option<PathBuf>,
}

/// Everything the hand-eye pipeline needs.
#[derive(Clone, Debug)]
pub struct HandeyeInputs {
    /// Sensor a (the parent).
    pub a: SensorInput,
    /// Sensor b (the child).
    pub b: SensorInput,
    /// A prior `result.json`.
    pub prior: Option<PathBuf>,
    /// Hand-eye parameters.
    pub params: HandEyeParams,
    /// Association parameters.
    pub association: AssociationParams,
    /// Shortest time a motion pair spans (0: consecutive poses) [s].
    pub pair_interval_s: f64,
    /// How the covariance files' step errors relate over a pair spanning several steps.
    pub step_errors: StepErrors,
}

/// What the pipeline produced.
pub struct HandeyeOutput {
    /// The solution.
    pub solution: HandEyeSolution,
    /// Warnings for the user (counts of what was skipped or fixed).
    pub warnings: Vec<String>,
    /// Motion pairs built.
    pub pairs: usize,
}

fn load(
    input: &SensorInput,
    step_errors: StepErrors,
    warnings: &mut Vec<String>,
) -> Result<(Trajectory, Option<CovarianceTable>)> {
    let (traj, report) = read_trajectory(&input.trajectory, input.format, input.times.as_deref())?;
    warnings.extend(report.warnings(&input.trajectory));
    if traj.len() < 2 {
        bail!(
            "{}: only {} pose(s); at least 2 are needed to form a motion",
            input.trajectory.display(),
            traj.len()
        );
    }
    let table = match &input.covariance {
        None => None,
        Some(path) => {
            let rows: Vec<(f64, Mat6)> = read_covariances(path)?
                .into_iter()
                .map(|r| (r.t_s, r.covariance))
                .collect();
            let (mut table, missing) = CovarianceTable::from_stamped(&traj, &rows, 1e-6);
            table.model = step_errors;
            if missing == traj.len() - 1 {
                bail!("{}: no row matches a pose stamp of {} (rows must carry the stamp of the pose that ends each motion)", path.display(), input.trajectory.display());
            }
            if missing > 0 {
                warnings.push(format!("{}: {missing} of {} motions have no covariance row; noise levels will be estimated from the residuals instead", path.display(), traj.len() - 1));
            }
            Some(table)
        }
    };
    Ok((traj, table))
}

fn load_prior(path: &Path) -> Result<Prior> {
    let res = lidarcal_io::result_json::read_result(path)?;
    let pose = res
        .parent_from_child()
        .context("prior has an unusable pose")?;
    let cov = res.covariance_matrix();
    Ok(Prior {
        a_from_b: pose,
        covariance: cov.cholesky().is_some().then_some(cov),
    })
}

/// Motion pairs from the two sensors' files.
pub fn build_pairs(inputs: &HandeyeInputs, warnings: &mut Vec<String>) -> Result<Vec<MotionPair>> {
    let (a, cov_a) = load(&inputs.a, inputs.step_errors, warnings)?;
    let (b, cov_b) = load(&inputs.b, inputs.step_errors, warnings)?;
    let assoc = associate(&a, &b, &inputs.association).with_context(|| {
        format!(
            "associating {} with {}",
            inputs.a.trajectory.display(),
            inputs.b.trajectory.display()
        )
    })?;
    if assoc.unmatched > 0 {
        warnings.push(format!("{} of {} poses of a had no pose of b within {} s (or an interpolation gap under {} s) and were skipped", assoc.unmatched, a.len(), inputs.association.max_dt_s, inputs.association.max_gap_s));
    }
    if assoc.interpolated > 0 {
        warnings.push(format!(
            "{} poses of b were interpolated on SE(3) to a's stamps",
            assoc.interpolated
        ));
    }
    Ok(motion_pairs_spanning(
        &assoc,
        (&a, cov_a.as_ref()),
        (&b, cov_b.as_ref()),
        inputs.pair_interval_s,
    ))
}

/// Run the pipeline.
pub fn run(inputs: &HandeyeInputs) -> Result<HandeyeOutput> {
    let mut warnings = Vec::new();
    let pairs = build_pairs(inputs, &mut warnings)?;
    let prior = inputs.prior.as_deref().map(load_prior).transpose()?;
    let solution = calibrate(&pairs, prior.as_ref(), &inputs.params)?;
    if pairs.iter().any(|p| p.a_covariance.is_some())
        && matches!(
            solution.noise,
            lidarcal_handeye::noise::NoiseModel::Isotropic { .. }
        )
    {
        warnings.push("covariances were given but not for every motion of both sensors (or not positive definite): the noise levels were estimated from the residuals instead".into());
    }
    Ok(HandeyeOutput {
        solution,
        warnings,
        pairs: pairs.len(),
    })
}
