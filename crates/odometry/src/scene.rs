//! Fitting the odometry's lengths to the scene: the voxels, the near-range cut and the first
//! correspondence threshold from how far the scans see.
//!
//! The defaults ([`OdometryParams::default`]) are those of an open scene, measured where
//! every median range of a scan is beyond 2.5 m: the simulated mine drift (6 m wide, scans'
//! median ranges 2.7-4.9 m), the small_gicp room (3.8 m), BALM's hand-held scans (5.2-6.4 m)
//! and the HDL-64E road (9.8-10.1 m). In a narrower place they fail: in a simulated drift
//! 2.4 m wide (median ranges 0.3-2.7 m), the 2 m near-range cut drops 65-100% of a scan's
//! points, the 1 m voxels hold both walls, and the segment drift was 1.3-2.0% (lidar_a) and
//! 2.1-22.9% (lidar_b) on seeds 1-2 (`bench/odometry_nees.py --drift 1.2,2.4`).
//!
//! So every length that scales with the space ([`crate::params::Fitted::LENGTHS`]) is multiplied by the scale
//! `median range / OPEN_SCENE_RANGE_M`, clamped to [`MIN_SCALE`, 1], and the near-range cut
//! by its square: the cut is there for the robot itself, which does not shrink with the
//! scene, but at the scale alone it would keep its 80% of the median range and drop half of a
//! narrow scene's points (2 m at a 2.5 m median; 1.3 m of a 1.6 m median); squared, it keeps
//! 64% at a 2 m median, 48% at 1.5 m, 32% at 1 m. The defaults stand
//! wherever the scans see as far as in the places they were measured, and only a narrower
//! place gets finer voxels. The scale is never above 1: coarser voxels on a road would be
//! faster, but the defaults already meet the real data's agreements there, and a coarser map
//! was not measured. The median range is the median over a few scans spread through the
//! recording of each scan's median range (one scan next to a wall or a box would mislead;
//! a recording read as a stream is sampled within its first scans, [`STREAM_SAMPLE_SPAN`]).
//!
//! The map voxel is fitted further, below [`MAP_OPEN_RANGE_M`]: scaled again by `median range
//! / MAP_OPEN_RANGE_M`, at most down to [`MAP_MIN_FACTOR`]. In the simulated 6 m tunnel
//! (median ranges 3-4.2 m, an open scene for the other lengths) 1 m voxels averaged the walls'
//! shape away along the axis: 0.8 m ones halved the worst segment drift (legged, 30 s, seeds
//! 301-320: 0.61% -> 0.33%) at the same CPU, where finer scan voxels cost 1.2-1.5x the time
//! for less (BENCHMARK.md, the map voxel in tunnels). At 5 m and beyond (BALM's hand-held scans, the roads)
//! the default stands. The rotation floor and the inflation below follow the voxel of the
//! scale alone, not this factor (see [`OdometryParams::fitted`]).
//!
//! The rotation floor and the inflation of the motion covariances were calibrated per voxel
//! size (`bench/odometry_nees.py`): 0.02 deg and 6.0 at 1 m, 0.04 deg and 6.75 at 0.5 m, map
//! and scan voxels scaled together. The scale's map voxel `v` [m] (the default times the
//! scale, or the config's) gets the floor `0.02 / v` and the inflation `6.0 + 1.5 (1 - v)`:
//! measured at the two ends, interpolated between, extrapolated below 0.5 m.
//!
//! Whatever the config file gives is kept ([`OdometryParams::given`]), and `fit_to_scene =
//! false` keeps every default.

use crate::params::{Fitted, OdometryParams};
use lidarcal_core::{PointCloud, Vec3};
use rustc_hash::{FxHashMap, FxHashSet};

/// A scan whose median range is at least this is an open scene: the defaults stand [m].
pub const OPEN_SCENE_RANGE_M: f64 = 2.5;

/// The smallest scale: voxels of a quarter of the defaults (0.25 m / 0.15 m).
pub const MIN_SCALE: f64 = 0.25;

/// A scan whose median range is below this gets a map voxel finer than the other lengths'
/// scale alone gives (see the module's note) [m].
pub const MAP_OPEN_RANGE_M: f64 = 5.0;

/// The smallest extra factor on the map voxel: 0.8, the finest measured (0.7 m voxels in the
/// tunnel drifted no less than 0.8 m ones and cost 10% more time).
pub const MAP_MIN_FACTOR: f64 = 0.8;

/// Scans sampled through a recording for the median range.
pub const SAMPLED_SCANS: usize = 9;

/// Sensor-frame cells for telling the robot's own returns [m].
const BODY_CELL_M: f64 = 0.1;

/// Fewest sampled scans for telling the robot's own returns.
pub const BODY_MIN_SCANS: usize = 5;

/// A cell holding a return in at least this share of the sampled scans moves with the lidar.
const BODY_SHARE: f64 = 0.8;

/// A scan more than this share of whose points are in such cells is of a robot that did not
/// move (all its points count).
const MAX_BODY_SHARE: f64 = 0.9;

/// Points of a scan the scene is judged on, every k-th (a median and the cells' occupancy need
/// no more; all of an HDL-64E's 120,000 took twice the odometry of its 10 scans).
const POINTS_PER_SCAN: usize = 4096;

/// Points nearer than this are not ranges (a driver's zeros for no return) [m].
const NO_RETURN_M: f64 = 0.05;

/// The map voxel at which `covariance_floor_deg` and `covariance_inflation`'s defaults were
/// calibrated [m].
const CALIBRATED_MAP_VOXEL_M: f64 = 1.0;

/// The inflation's rise per metre of map voxel below [`CALIBRATED_MAP_VOXEL_M`] (6.0 at 1 m,
/// 6.75 at 0.5 m).
const INFLATION_PER_M: f64 = 1.5;

/// What the scans said of the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scene {
    /// Median over the sampled scans of each scan's median range [m].
    pub median_range_m: f64,
    /// Scans that gave a range.
    pub scans: usize,
    /// The lengths' scale, in [`MIN_SCALE`, 1].
    pub scale: f64,
    /// The map voxel's extra factor, in [`MAP_MIN_FACTOR`, 1].
    pub map_factor: f64,
    /// The share of the sampled points left out as the robot itself.
    pub body_fraction: f64,
}

impl Scene {
    /// The scene of `clouds` (a few scans of a recording); `None` when none has a point.
    /// With [`BODY_MIN_SCANS`] scans or more, the points in cells that hold a return in
    /// nearly every scan ([`BODY_SHARE`]) are the robot itself and not counted (see
    /// [`static_cells`]).
    pub fn of<'a>(clouds: impl IntoIterator<Item = &'a PointCloud>) -> Option<Self> {
        let thinned: Vec<Vec<Vec3>> = clouds.into_iter().map(thin).collect();
        let body = static_cells(&thinned);
        let (mut kept, mut total) = (0usize, 0usize);
        let mut medians = Vec::new();
        for points in &thinned {
            let ranges = |skip_body: bool| -> Vec<f64> {
                points
                    .iter()
                    .filter(|p| !(skip_body && body.contains(&cell(p))))
                    .map(|p| p.norm())
                    .filter(|r| r.is_finite() && *r > NO_RETURN_M)
                    .collect()
            };
            let all = ranges(false);
            let mut scene = ranges(true);
            // A scan that is nearly all "body" is a robot that did not move: all of it counts.
            if (scene.len() as f64) < (1.0 - MAX_BODY_SHARE) * all.len() as f64 {
                scene = all.clone();
            }
            total += all.len();
            kept += scene.len();
            if !scene.is_empty() {
                medians.push(median(&mut scene));
            }
        }
        if medians.is_empty() {
            return None;
        }
        let median_range_m = median(&mut medians);
        Some(Self {
            median_range_m,
            scans: medians.len(),
            scale: (median_range_m / OPEN_SCENE_RANGE_M).clamp(MIN_SCALE, 1.0),
            map_factor: (median_range_m / MAP_OPEN_RANGE_M).clamp(MAP_MIN_FACTOR, 1.0),
            body_fraction: 1.0 - kept as f64 / total.max(1) as f64,
        })
    }

    /// Whether the lengths other than the map voxel keep their defaults (an open scene).
    pub fn is_open(&self) -> bool {
        self.scale >= 1.0
    }

    /// Whether every default stands, the map voxel's too.
    pub fn keeps_defaults(&self) -> bool {
        self.is_open() && self.map_factor >= 1.0
    }
}

/// A source that reads only as a stream is sampled within its first this many scans (20 s
/// at 10 Hz): sampling the whole of an hour's recording would read it twice.
pub const STREAM_SAMPLE_SPAN: usize = 200;

/// The scans of `source` to sample: [`sampled_indices`] over the whole of it, or over its
/// first [`STREAM_SAMPLE_SPAN`] when it reads only as a stream.
pub fn sampled_scans(source: &dyn crate::ScanSource) -> Vec<usize> {
    let n = source.len();
    sampled_indices(if source.reads_any_scan_cheaply() {
        n
    } else {
        n.min(STREAM_SAMPLE_SPAN)
    })
}

/// The indices of at most [`SAMPLED_SCANS`] scans spread evenly over `n`.
pub fn sampled_indices(n: usize) -> Vec<usize> {
    if n <= SAMPLED_SCANS {
        return (0..n).collect();
    }
    let mut out: Vec<usize> = (0..SAMPLED_SCANS)
        .map(|i| i * (n - 1) / (SAMPLED_SCANS - 1))
        .collect();
    out.dedup();
    out
}

/// Every k-th point of `cloud`, at most [`POINTS_PER_SCAN`] of them.
fn thin(cloud: &PointCloud) -> Vec<Vec3> {
    let stride = cloud.points.len().div_ceil(POINTS_PER_SCAN).max(1);
    cloud.points.iter().step_by(stride).copied().collect()
}

/// The cell of a sensor-frame point ([`BODY_CELL_M`]).
fn cell(p: &Vec3) -> [i32; 3] {
    let k = |v: f64| (v / BODY_CELL_M).floor().clamp(-1e6, 1e6) as i32;
    [k(p.x), k(p.y), k(p.z)]
}

/// The sensor-frame cells that hold a return in at least [`BODY_SHARE`] of `clouds` (at least
/// [`BODY_MIN_SCANS`] of them, spread through a recording): what moves with the lidar, the
/// robot's own body (the demo's lidar_b: 39% of its returns from a case 7 cm beside it), whose
/// near ranges would otherwise pass for a narrow scene. A floor or a wall that keeps its place
/// relative to the lidar counts too; leaving those out only makes the scene look wider.
fn static_cells(clouds: &[Vec<Vec3>]) -> FxHashSet<[i32; 3]> {
    if clouds.len() < BODY_MIN_SCANS {
        return FxHashSet::default();
    }
    let mut counts: FxHashMap<[i32; 3], usize> = FxHashMap::default();
    for points in clouds {
        let cells: FxHashSet<[i32; 3]> = points
            .iter()
            .filter(|p| p.iter().all(|v| v.is_finite()) && p.norm() > NO_RETURN_M)
            .map(cell)
            .collect();
        for c in cells {
            *counts.entry(c).or_default() += 1;
        }
    }
    let least = (BODY_SHARE * clouds.len() as f64).ceil() as usize;
    counts
        .into_iter()
        .filter(|(_, n)| *n >= least)
        .map(|(c, _)| c)
        .collect()
}

fn median(v: &mut [f64]) -> f64 {
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, f64::total_cmp);
    *m
}

impl OdometryParams {
    /// These parameters fitted to `scene` (see the module's note): the lengths the config did
    /// not give scaled, and the rotation floor and inflation that the map voxel calls for,
    /// unless given. Unchanged when `fit_to_scene` is off.
    pub fn fitted(&self, scene: &Scene) -> OdometryParams {
        let mut p = self.clone();
        if !self.fit_to_scene {
            return p;
        }
        let s = scene.scale;
        // The floor and the inflation were calibrated with the map and scan voxels scaled
        // together; the map voxel's own factor leaves them as the scale sets them (the tunnel,
        // seeds 301-320, 0.83 m map voxels: NEES mean 4.16 / 4.17 and 0.62% / 0.69% beyond the
        // 99.9% quantile with those of 1 m, as at 1 m; with those of 0.83 m, 3.73 / 3.72: too
        // wide).
        let calibrated_voxel = if self.is_given(Fitted::MapVoxel) {
            self.map_voxel_m
        } else {
            self.map_voxel_m * s
        };
        for (key, value, factor) in [
            (Fitted::MapVoxel, &mut p.map_voxel_m, s * scene.map_factor),
            (Fitted::ScanVoxel, &mut p.scan_voxel_m, s),
            (Fitted::CoarseVoxel, &mut p.coarse_voxel_m, s),
            (Fitted::MinRange, &mut p.min_range_m, s * s),
            (Fitted::InitialThreshold, &mut p.initial_threshold_m, s),
        ] {
            if !self.is_given(key) {
                *value *= factor;
            }
        }
        let finer = (CALIBRATED_MAP_VOXEL_M / calibrated_voxel).max(1.0);
        if !self.is_given(Fitted::CovarianceFloor) {
            p.covariance_floor_deg = self.covariance_floor_deg * finer;
        }
        if !self.is_given(Fitted::CovarianceInflation) {
            p.covariance_inflation = self.covariance_inflation
                + INFLATION_PER_M * (CALIBRATED_MAP_VOXEL_M - calibrated_voxel).max(0.0);
        }
        p
    }

    /// Whether the config file gave `p` (see [`OdometryParams::given`]).
    pub fn is_given(&self, p: Fitted) -> bool {
        self.given.contains(&p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each fitted parameter's key is a key of the odometry's section, so that renaming a
    /// field cannot silently make the fit overrule a user's value; and the lengths are fitted.
    #[test]
    fn every_fitted_parameter_is_a_config_key() {
        let table: toml::Table =
            toml::from_str(&toml::to_string(&OdometryParams::default()).unwrap()).unwrap();
        for f in Fitted::ALL {
            assert!(
                table.contains_key(f.key()),
                "'{}' is not a key of [odometry]",
                f.key()
            );
        }
        let keys: Vec<String> = table.keys().cloned().collect();
        assert_eq!(Fitted::among(&keys), Fitted::ALL.to_vec());
        let scene = Scene::of(&[ring(1.0, 100)]).unwrap();
        let mut p = OdometryParams::default();
        let fitted = p.fitted(&scene);
        assert!(fitted.map_voxel_m < p.map_voxel_m, "{scene:?}");
        p.given = vec![Fitted::MapVoxel];
        assert_eq!(p.fitted(&scene).map_voxel_m, p.map_voxel_m);
    }

    fn ring(radius: f64, n: usize) -> PointCloud {
        let points = (0..n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                Vec3::new(radius * a.cos(), radius * a.sin(), 0.0)
            })
            .collect();
        PointCloud {
            points,
            ..Default::default()
        }
    }

    #[test]
    fn an_open_scene_keeps_every_default() {
        let scans = [ring(6.0, 100), ring(18.0, 100), ring(5.2, 100)];
        let scene = Scene::of(&scans).unwrap();
        assert_eq!(scene.median_range_m, 6.0);
        assert!(scene.is_open() && scene.keeps_defaults());
        let d = OdometryParams::default();
        assert_eq!(d.fitted(&scene), d);
    }

    /// A tunnel: open for every length but the map voxel, which follows the median range
    /// below 5 m down to 0.8 of the default; the floor and the inflation keep the defaults.
    #[test]
    fn a_tunnel_gets_a_finer_map_voxel_only() {
        let d = OdometryParams::default();
        for (range, factor) in [(3.0, 0.8), (4.0, 0.8), (4.5, 0.9)] {
            let scene = Scene::of(&[ring(range, 100)]).unwrap();
            assert!(scene.is_open() && !scene.keeps_defaults(), "{scene:?}");
            let p = d.fitted(&scene);
            assert!((p.map_voxel_m - factor).abs() < 1e-12, "{range}: {p:?}");
            let same = OdometryParams {
                map_voxel_m: d.map_voxel_m,
                ..p
            };
            assert_eq!(same, d, "nothing else changes");
        }
    }

    #[test]
    fn a_narrow_scene_scales_the_lengths_and_the_floor_follows_the_voxel() {
        let mut scans = vec![ring(1.25, 100); 4];
        scans.push(ring(30.0, 100)); // one scan down a cross-cut does not decide
        let mut nans = ring(1.25, 10);
        nans.points.push(Vec3::new(f64::NAN, 0.0, 0.0));
        nans.points.push(Vec3::zeros());
        scans.push(nans);
        let scene = Scene::of(&scans).unwrap();
        assert!((scene.scale - 0.5).abs() < 1e-12, "{scene:?}");
        let d = OdometryParams::default();
        let p = d.fitted(&scene);
        assert!(
            (p.map_voxel_m - 0.4).abs() < 1e-12,
            "the scale and the map's 0.8"
        );
        assert!((p.scan_voxel_m - 0.3).abs() < 1e-12);
        assert!((p.min_range_m - 0.5).abs() < 1e-12, "the cut at the square");
        assert!((p.coarse_voxel_m - 1.5).abs() < 1e-12);
        assert!(
            (p.covariance_floor_deg - 0.04).abs() < 1e-12,
            "as the 0.5 m scale sets it"
        );
        assert!((p.covariance_inflation - (d.covariance_inflation + 0.75)).abs() < 1e-12);
        assert_eq!(p.max_range_m, d.max_range_m, "not a length of the space");
        // A pipe: no finer than a quarter.
        let pipe = Scene::of(&[ring(0.2, 50)]).unwrap();
        assert_eq!(pipe.scale, MIN_SCALE);
        assert!(Scene::of(&[PointCloud::default()]).is_none());
    }

    #[test]
    fn what_the_config_gave_is_kept() {
        let scene = Scene::of(&[ring(1.0, 100)]).unwrap();
        let given = OdometryParams {
            map_voxel_m: 0.5,
            covariance_inflation: 7.0,
            given: vec![Fitted::MapVoxel, Fitted::CovarianceInflation],
            ..Default::default()
        };
        let p = given.fitted(&scene);
        assert_eq!(p.map_voxel_m, 0.5);
        assert_eq!(p.covariance_inflation, 7.0);
        assert!((p.scan_voxel_m - 0.6 * 0.4).abs() < 1e-12);
        assert!(
            (p.covariance_floor_deg - 0.04).abs() < 1e-12,
            "the given voxel's floor"
        );
        let off = OdometryParams {
            fit_to_scene: false,
            ..Default::default()
        };
        assert_eq!(off.fitted(&scene), off);
    }

    /// The demo's lidar_b, worse: a case beside the lidar holds 60% of the returns in every
    /// scan; left out, the scene is the open tunnel it is.
    #[test]
    fn the_robots_own_returns_are_not_the_scene() {
        let scans: Vec<PointCloud> = (0..9)
            .map(|k| {
                let mut c = ring(3.0, 600);
                for p in &mut c.points {
                    p.x += 0.37 * k as f64; // the robot moved: the walls' cells change
                }
                for i in 0..900 {
                    let a = i as f64 * 0.0033;
                    c.points.push(Vec3::new(0.1 + 0.001 * a, 0.12, 0.01 * a));
                }
                c
            })
            .collect();
        let scene = Scene::of(&scans).unwrap();
        assert!(scene.is_open(), "{scene:?}");
        assert!((scene.body_fraction - 0.6).abs() < 0.02, "{scene:?}");
        // Taken whole, the case would have made it narrow.
        let few = Scene::of(&scans[..BODY_MIN_SCANS - 1]).unwrap();
        assert!(!few.is_open() && few.body_fraction == 0.0, "{few:?}");
        // A robot that never moved: everything is static, and all of it counts.
        let still = vec![ring(1.0, 100); 9];
        let s = Scene::of(&still).unwrap();
        assert!(
            (s.median_range_m - 1.0).abs() < 1e-9 && s.body_fraction == 0.0,
            "{s:?}"
        );
    }

    #[test]
    fn samples_spread_over_the_recording() {
        assert_eq!(sampled_indices(3), vec![0, 1, 2]);
        let s = sampled_indices(1000);
        assert_eq!(s.len(), SAMPLED_SCANS);
        assert_eq!((s[0], *s.last().unwrap()), (0, 999));
        assert!(sampled_indices(0).is_empty());
    }
}
