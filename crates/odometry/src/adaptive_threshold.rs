//! KISS-ICP's adaptive threshold (sec. III-C, eq. 4-6): the correspondence distance follows the
//! standard deviation of the constant-velocity model's recent errors, measured as how far the
//! error would move a point at the maximum range.

use lidarcal_core::Pose;

/// The threshold's state.
#[derive(Clone, Debug)]
pub struct AdaptiveThreshold {
    initial_m: f64,
    min_motion_m: f64,
    max_range_m: f64,
    sum_sq: f64,
    count: usize,
}

impl AdaptiveThreshold {
    /// With KISS-ICP's initial threshold, minimum motion and the sensor's maximum range.
    pub fn new(initial_m: f64, min_motion_m: f64, max_range_m: f64) -> Self {
        Self {
            initial_m,
            min_motion_m,
            max_range_m,
            sum_sq: 0.0,
            count: 0,
        }
    }

    /// Eq. 4: the largest displacement the pose error `deviation` causes within the range.
    pub fn model_error(&self, deviation: &Pose) -> f64 {
        let theta = deviation.rotation.angle();
        2.0 * self.max_range_m * (theta / 2.0).sin() + deviation.translation.vector.norm()
    }

    /// Record the deviation of the prediction from the registered pose, given the motion.
    pub fn update(&mut self, deviation: &Pose, motion: &Pose) {
        if motion.translation.vector.norm() >= self.min_motion_m {
            let e = self.model_error(deviation);
            self.sum_sq += e * e;
            self.count += 1;
        }
    }

    /// Eq. 6: the current threshold sigma [m].
    pub fn sigma_m(&self) -> f64 {
        if self.count == 0 {
            self.initial_m
        } else {
            (self.sum_sq / self.count as f64).sqrt()
        }
    }
}
