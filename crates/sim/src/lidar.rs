//! Spinning lidar models and their scans: per-point time within the sweep (motion distortion),
//! range noise, dropout and maximum range.

use crate::raycast::Caster;
use glam::{vec3a, Vec3A};
use lidarcal_core::{PointCloud, Pose, Vec3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// A lidar model.
#[derive(Clone, Debug, PartialEq)]
pub struct LidarModel {
    /// Beam elevations [deg].
    pub elevations_deg: Vec<f64>,
    /// Firings per revolution.
    pub azimuths: usize,
    /// Revolutions per second [Hz].
    pub rate_hz: f64,
    /// Maximum range [m].
    pub max_range_m: f64,
    /// Range noise standard deviation [m].
    pub range_noise_m: f64,
    /// Probability that a return is lost.
    pub dropout: f64,
}

impl LidarModel {
    /// Velodyne VLP-16: 16 beams from -15 to +15 deg, 1800 azimuths, 10 Hz, 100 m.
    pub fn vlp16() -> Self {
        Self {
            elevations_deg: (0..16).map(|k| -15.0 + 2.0 * k as f64).collect(),
            azimuths: 1800,
            rate_hz: 10.0,
            max_range_m: 100.0,
            range_noise_m: 0.01,
            dropout: 0.0,
        }
    }

    /// Ouster OS1-64: 64 beams over +-22.5 deg, 1024 azimuths, 10 Hz, 120 m.
    pub fn os1_64() -> Self {
        Self {
            elevations_deg: (0..64).map(|k| -22.5 + 45.0 * k as f64 / 63.0).collect(),
            azimuths: 1024,
            rate_hz: 10.0,
            max_range_m: 120.0,
            range_noise_m: 0.01,
            dropout: 0.0,
        }
    }

    /// Rays per scan.
    pub fn rays(&self) -> usize {
        self.elevations_deg.len() * self.azimuths
    }
}

/// Cast one sweep starting at `t0_s`; `world_from_sensor(t)` gives the sensor pose at time `t`
/// (the sweep is distorted by the motion, as a real spinning lidar's is). Points are in the
/// sensor frame at their own firing time, with per-point time relative to `t0_s` and ring.
pub fn scan(
    caster: &Caster,
    model: &LidarModel,
    t0_s: f64,
    world_from_sensor: impl Fn(f64) -> Pose,
    seed: u64,
) -> PointCloud {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, model.range_noise_m.max(0.0))
        .unwrap_or_else(|_| Normal::new(0.0, 0.0).unwrap_or_else(|_| unreachable!()));
    let (sin_el, cos_el): (Vec<f64>, Vec<f64>) = model
        .elevations_deg
        .iter()
        .map(|e| e.to_radians().sin_cos())
        .unzip();
    let mut cloud = PointCloud {
        time_s: Some(Vec::new()),
        ring: Some(Vec::new()),
        intensity: Some(Vec::new()),
        ..Default::default()
    };
    let period = 1.0 / model.rate_hz;
    for a in 0..model.azimuths {
        let dt = period * a as f64 / model.azimuths as f64;
        let pose = world_from_sensor(t0_s + dt);
        let az = std::f64::consts::TAU * a as f64 / model.azimuths as f64;
        let (sa, ca) = az.sin_cos();
        let origin = pose.translation.vector;
        let o = vec3a(origin.x as f32, origin.y as f32, origin.z as f32);
        for (k, (se, ce)) in sin_el.iter().zip(&cos_el).enumerate() {
            let local = Vec3::new(ce * ca, ce * sa, *se);
            let d = pose.rotation * local;
            let dir: Vec3A = vec3a(d.x as f32, d.y as f32, d.z as f32);
            let hit = caster.cast(o, dir, model.max_range_m as f32);
            let noisy = model.range_noise_m > 0.0;
            let r = match hit {
                Some(r) => r as f64 + if noisy { noise.sample(&mut rng) } else { 0.0 },
                None => continue,
            };
            if model.dropout > 0.0 && rng.gen::<f64>() < model.dropout {
                continue;
            }
            cloud.points.push(local * r);
            if let Some(t) = &mut cloud.time_s {
                t.push(dt);
            }
            if let Some(g) = &mut cloud.ring {
                g.push(k as u16);
            }
            if let Some(i) = &mut cloud.intensity {
                i.push((100.0 / (1.0 + r)) as f32);
            }
        }
    }
    cloud
}
