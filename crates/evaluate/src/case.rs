//! One lidar judged over every window: the others' surfaces built once per window where the
//! run places them, then any placement of this lidar scored against them.

use crate::metrics::{lidar_metrics, Surfaces, Values};
use crate::params::EvaluateParams;
use crate::window::{LidarScan, Placement, Window};
use lidarcal_core::{Trajectory, Vec3};
use rayon::prelude::*;

/// One lidar of the rig against the others, over every window.
pub struct Case<'a> {
    reference: &'a Trajectory,
    windows: &'a [Window],
    /// This lidar's scans in each window, thinned at `params.voxel_m` in its own frame (so
    /// that every placement moves the same points).
    mine: Vec<Vec<LidarScan>>,
    surfaces: Vec<Option<Surfaces>>,
    params: &'a EvaluateParams,
}

impl<'a> Case<'a> {
    /// Lidar `lidar` against the others where `run` places every lidar (the others stay
    /// there whatever placement of this lidar is scored, so that a difference is this
    /// lidar's alone).
    pub fn new(
        reference: &'a Trajectory,
        windows: &'a [Window],
        lidar: usize,
        run: &[Placement],
        params: &'a EvaluateParams,
    ) -> Self {
        let mine: Vec<Vec<LidarScan>> = windows
            .iter()
            .map(|w| thinned(&w.scans[lidar], params))
            .collect();
        let surfaces = windows
            .par_iter()
            .enumerate()
            .map(|(index, w)| {
                let others: Vec<(Vec3, Vec<Vec3>, bool)> = (0..w.scans.len())
                    .filter(|&j| j != lidar)
                    .flat_map(|j| {
                        let placed = w.placed(reference, j, &run[j]);
                        let step = placed.len().div_ceil(params.ray_scans).max(1);
                        placed
                            .into_iter()
                            .enumerate()
                            .map(move |(i, (o, p))| (o, p, i % step == step / 2))
                    })
                    .collect();
                Surfaces::new(&others, params, index * params.free_space_phases)
            })
            .collect();
        Self {
            reference,
            windows,
            mine,
            surfaces,
            params,
        }
    }

    /// Windows with the others' surfaces and this lidar's points in them.
    pub fn usable_windows(&self) -> usize {
        self.surfaces.iter().flatten().count()
    }

    /// Each window's values with this lidar placed by `placement`.
    pub fn values(&self, placement: &Placement) -> Vec<Values> {
        self.windows
            .par_iter()
            .zip(&self.surfaces)
            .zip(&self.mine)
            .map(|((w, s), scans)| {
                let Some(s) = s else {
                    return Values::default();
                };
                let mine: Vec<(Vec3, Vec3)> = w
                    .place(self.reference, scans, placement)
                    .into_iter()
                    .flat_map(|(o, p)| p.into_iter().map(move |p| (o, p)))
                    .collect();
                if mine.is_empty() {
                    return Values::default();
                }
                lidar_metrics(&mine, s, self.params)
            })
            .collect()
    }
}

/// A lidar's scans in a window thinned at `params.voxel_m` in its own frame, every n-th
/// point kept so that at most `params.max_points` remain in all.
fn thinned(scans: &[LidarScan], params: &EvaluateParams) -> Vec<LidarScan> {
    let thin: Vec<LidarScan> = scans
        .iter()
        .map(|s| LidarScan {
            reference_time_s: s.reference_time_s,
            points: lidarcal_registration::voxel::voxel_downsample(&s.points, params.voxel_m),
        })
        .collect();
    let total: usize = thin.iter().map(|s| s.points.len()).sum();
    let step = total.div_ceil(params.max_points).max(1);
    thin.into_iter()
        .map(|s| LidarScan {
            reference_time_s: s.reference_time_s,
            points: s.points.into_iter().step_by(step).collect(),
        })
        .collect()
}
