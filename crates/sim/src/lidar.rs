//! Lidar models and their scans: spinning multi-beam lidars (VLP-16, HDL-32E, OS1-64, OS1-128) and a
//! Livox-like non-repetitive rosette; per-point time within the sweep (motion distortion), range
//! noise, dropout, maximum range and self-occlusion by the robot's body.

use crate::raycast::Caster;
use glam::{vec3a, Vec3A};
use lidarcal_core::{PointCloud, Pose, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// How a lidar's beams sweep the scene.
#[derive(Clone, Debug, PartialEq)]
pub enum Pattern {
    /// A spinning head: every beam fires at each of `azimuths` angles per revolution.
    Spinning {
        /// Beam elevations [deg].
        elevations_deg: Vec<f64>,
        /// Firings per revolution.
        azimuths: usize,
    },
    /// Two counter-rotating prisms (Livox Mid/Avia-like): a rosette inside a cone of half-angle
    /// `half_fov_deg` about the sensor's x axis that never repeats, since the pattern's phase
    /// runs on with absolute time.
    Rosette {
        /// Half-angle of the field of view [deg].
        half_fov_deg: f64,
        /// Points per second.
        points_per_s: f64,
    },
}

/// A lidar model.
#[derive(Clone, Debug, PartialEq)]
pub struct LidarModel {
    /// Beam pattern.
    pub pattern: Pattern,
    /// Scans per second [Hz].
    pub rate_hz: f64,
    /// Maximum range [m].
    pub max_range_m: f64,
    /// Range noise standard deviation [m].
    pub range_noise_m: f64,
    /// Probability that a return is lost.
    pub dropout: f64,
    /// Each point is taken at its own firing time as the sensor moves (true: a real lidar);
    /// false casts the whole scan from the pose at its start and stamps every point 0.
    pub motion_distortion: bool,
}

fn spinning(beams: usize, lo_deg: f64, hi_deg: f64, azimuths: usize, range: f64) -> LidarModel {
    LidarModel {
        pattern: Pattern::Spinning {
            elevations_deg: (0..beams)
                .map(|k| lo_deg + (hi_deg - lo_deg) * k as f64 / (beams - 1) as f64)
                .collect(),
            azimuths,
        },
        rate_hz: 10.0,
        max_range_m: range,
        range_noise_m: 0.01,
        dropout: 0.0,
        motion_distortion: true,
    }
}

impl LidarModel {
    /// Velodyne VLP-16: 16 beams from -15 to +15 deg, 1800 azimuths, 10 Hz, 100 m.
    pub fn vlp16() -> Self {
        spinning(16, -15.0, 15.0, 1800, 100.0)
    }

    /// Velodyne HDL-32E: 32 beams from -30.67 to +10.67 deg (1.33 deg apart), 2170 azimuths
    /// (about 69k points a sweep, as in the small_gicp pair), 10 Hz, 100 m.
    pub fn hdl32() -> Self {
        spinning(32, -30.67, 10.67, 2170, 100.0)
    }

    /// Ouster OS1-64: 64 beams over +-22.5 deg, 1024 azimuths, 10 Hz, 120 m.
    pub fn os1_64() -> Self {
        spinning(64, -22.5, 22.5, 1024, 120.0)
    }

    /// Ouster OS1-128: 128 beams over +-22.5 deg, 1024 azimuths, 10 Hz, 120 m.
    pub fn os1_128() -> Self {
        spinning(128, -22.5, 22.5, 1024, 120.0)
    }

    /// Livox Mid-70-like: a 70.4 deg circular rosette, 100k points per second, 10 Hz, 90 m.
    pub fn livox() -> Self {
        Self {
            pattern: Pattern::Rosette {
                half_fov_deg: 35.2,
                points_per_s: 100_000.0,
            },
            rate_hz: 10.0,
            max_range_m: 90.0,
            range_noise_m: 0.02,
            dropout: 0.0,
            motion_distortion: true,
        }
    }

    /// A model by its command-line name (`vlp16`, `hdl32`, `os1-64`, `os1-128`, `livox`).
    pub fn from_name(name: &str) -> Option<Self> {
        Some(match name {
            "vlp16" => Self::vlp16(),
            "hdl32" => Self::hdl32(),
            "os1-64" => Self::os1_64(),
            "os1-128" => Self::os1_128(),
            "livox" => Self::livox(),
            _ => return None,
        })
    }

    /// Rays per scan.
    pub fn rays(&self) -> usize {
        match &self.pattern {
            Pattern::Spinning {
                elevations_deg,
                azimuths,
            } => elevations_deg.len() * azimuths,
            Pattern::Rosette { points_per_s, .. } => (points_per_s / self.rate_hz) as usize,
        }
    }

    /// Every ray of the scan that starts at `t0_s`: (time after `t0_s` [s], unit direction in
    /// the sensor frame, ring), in firing order.
    fn firings(&self, t0_s: f64, mut emit: impl FnMut(f64, Vec3, u16)) {
        let period = 1.0 / self.rate_hz;
        match &self.pattern {
            Pattern::Spinning {
                elevations_deg,
                azimuths,
            } => {
                let beams: Vec<(f64, f64)> = elevations_deg
                    .iter()
                    .map(|e| e.to_radians().sin_cos())
                    .collect();
                for a in 0..*azimuths {
                    let dt = period * a as f64 / *azimuths as f64;
                    let (sa, ca) = (std::f64::consts::TAU * a as f64 / *azimuths as f64).sin_cos();
                    for (k, (se, ce)) in beams.iter().enumerate() {
                        emit(dt, Vec3::new(ce * ca, ce * sa, *se), k as u16);
                    }
                }
            }
            Pattern::Rosette {
                half_fov_deg,
                points_per_s,
            } => {
                // Two prisms deflect by half the field each and turn in opposite directions at
                // incommensurate rates: the sum traces a rosette that fills the cone over time.
                let half = half_fov_deg.to_radians() / 2.0;
                let (w1, w2) = (
                    2.0 * std::f64::consts::PI * 17.3,
                    2.0 * std::f64::consts::PI * 11.1,
                );
                let n = (points_per_s / self.rate_hz) as usize;
                for i in 0..n {
                    let dt = period * i as f64 / n as f64;
                    let t = t0_s + dt;
                    let (s1, c1) = (w1 * t).sin_cos();
                    let (s2, c2) = (-w2 * t).sin_cos();
                    let (u, v) = (half * (c1 + c2), half * (s1 + s2));
                    let off = (u * u + v * v).sqrt();
                    let (so, co) = off.sin_cos();
                    let (sp, cp) = if off > 1e-12 {
                        (v / off, u / off)
                    } else {
                        (0.0, 1.0)
                    };
                    emit(dt, Vec3::new(co, so * cp, so * sp), 0);
                }
            }
        }
    }
}

/// Axis-aligned boxes of the robot's body in the robot frame, which block the lidars' rays (a
/// blocked ray returns the body's surface, as a real lidar does; odometry drops such near
/// points by its minimum range).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Body {
    /// `(min corner, max corner)` of each box [m].
    pub boxes: Vec<(Vec3, Vec3)>,
}

impl Body {
    /// Nearest distance along `dir` from `origin` (robot frame) to a box, if any.
    pub fn hit(&self, origin: &Vec3, dir: &Vec3) -> Option<f64> {
        let mut best: Option<f64> = None;
        for (lo, hi) in &self.boxes {
            let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
            let mut inside = true;
            for k in 0..3 {
                if dir[k].abs() < 1e-12 {
                    if origin[k] < lo[k] || origin[k] > hi[k] {
                        inside = false;
                        break;
                    }
                    continue;
                }
                let (a, b) = ((lo[k] - origin[k]) / dir[k], (hi[k] - origin[k]) / dir[k]);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
            if inside && t0 <= t1 && t0 > 0.0 && best.is_none_or(|b| t0 < b) {
                best = Some(t0);
            }
        }
        best
    }
}

impl Mount<'_> {
    /// Fraction of the lidar's rays that the body blocks (whatever the world).
    pub fn blocked_fraction(&self, model: &LidarModel) -> f64 {
        let (mut blocked, mut all) = (0usize, 0usize);
        let o = self.robot_from_sensor.translation.vector;
        model.firings(0.0, |_, local, _| {
            all += 1;
            if self
                .body
                .hit(&o, &(self.robot_from_sensor.rotation * local))
                .is_some()
            {
                blocked += 1;
            }
        });
        blocked as f64 / all.max(1) as f64
    }
}

/// What blocks a lidar's view: the robot's body and where the lidar sits on it.
#[derive(Clone, Copy, Debug)]
pub struct Mount<'a> {
    /// The body.
    pub body: &'a Body,
    /// `robot_from_sensor`.
    pub robot_from_sensor: Pose,
}

/// Cast one sweep starting at `t0_s`; `world_from_sensor(t)` gives the sensor pose at time `t`
/// (the sweep is distorted by the motion, as a real lidar's is). Points are in the sensor frame
/// at their own firing time, with per-point time relative to `t0_s` and ring. `mount`, when
/// given, blocks rays with the robot's body.
pub fn scan_mounted(
    caster: &Caster,
    model: &LidarModel,
    t0_s: f64,
    world_from_sensor: impl Fn(f64) -> Pose,
    mount: Option<Mount>,
    seed: u64,
) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, model.range_noise_m.max(0.0))
        .unwrap_or_else(|_| Normal::new(0.0, 0.0).unwrap_or_else(|_| unreachable!()));
    let mut cloud = PointCloud {
        time_s: Some(Vec::new()),
        ring: Some(Vec::new()),
        intensity: Some(Vec::new()),
        ..Default::default()
    };
    let (mut times, mut rings, mut intensity) = (Vec::new(), Vec::new(), Vec::new());
    // The pose changes smoothly: evaluate it once per distinct firing time.
    let mut last: Option<(f64, Pose)> = None;
    model.firings(t0_s, |dt, local, ring| {
        let dt = if model.motion_distortion { dt } else { 0.0 };
        let pose = match last {
            Some((t, p)) if t == dt => p,
            _ => {
                let p = world_from_sensor(t0_s + dt);
                last = Some((dt, p));
                p
            }
        };
        let origin = pose.translation.vector;
        let d = pose.rotation * local;
        let hit = caster.cast(
            vec3a(origin.x as f32, origin.y as f32, origin.z as f32),
            Vec3A::new(d.x as f32, d.y as f32, d.z as f32),
            model.max_range_m as f32,
        );
        let mut range = hit.map(f64::from);
        if let Some(m) = &mount {
            let o = m.robot_from_sensor.translation.vector;
            if let Some(b) = m.body.hit(&o, &(m.robot_from_sensor.rotation * local)) {
                range = Some(range.map_or(b, |r| r.min(b)));
            }
        }
        let Some(r) = range else { return };
        let r = r + if model.range_noise_m > 0.0 {
            noise.sample(&mut rng)
        } else {
            0.0
        };
        if model.dropout > 0.0 && rng.gen::<f64>() < model.dropout {
            return;
        }
        cloud.points.push(local * r);
        times.push(dt);
        rings.push(ring);
        intensity.push((100.0 / (1.0 + r)) as f32);
    });
    cloud.time_s = Some(times);
    cloud.ring = Some(rings);
    cloud.intensity = Some(intensity);
    cloud
}

/// [`scan_mounted`] without a body.
pub fn scan(
    caster: &Caster,
    model: &LidarModel,
    t0_s: f64,
    world_from_sensor: impl Fn(f64) -> Pose,
    seed: u64,
) -> PointCloud {
    scan_mounted(caster, model, t0_s, world_from_sensor, None, seed)
}
