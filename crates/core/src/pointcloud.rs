//! Point clouds in the sensor frame, with the optional per-point channels lidars give.

use crate::Vec3;

/// One scan: points in the sensor frame [m] and optional per-point channels, all the same length.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointCloud {
    /// Points [m].
    pub points: Vec<Vec3>,
    /// Intensity or reflectivity (sensor units).
    pub intensity: Option<Vec<f32>>,
    /// Time of each point relative to the scan's stamp [s] (for deskewing).
    pub time_s: Option<Vec<f64>>,
    /// Laser ring (row) index.
    pub ring: Option<Vec<u16>>,
}

impl PointCloud {
    /// A cloud of bare points.
    pub fn from_points(points: Vec<Vec3>) -> Self {
        Self {
            points,
            ..Default::default()
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// True when there are no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Keep the points where `keep` is true (all channels together); returns how many were dropped.
    pub fn retain(&mut self, keep: &[bool]) -> usize {
        fn filter<T: Copy>(v: &mut Vec<T>, keep: &[bool]) {
            let mut k = keep.iter();
            v.retain(|_| *k.next().unwrap_or(&false));
        }
        let before = self.points.len();
        filter(&mut self.points, keep);
        if let Some(v) = &mut self.intensity {
            filter(v, keep);
        }
        if let Some(v) = &mut self.time_s {
            filter(v, keep);
        }
        if let Some(v) = &mut self.ring {
            filter(v, keep);
        }
        before - self.points.len()
    }

    /// Drop points with a NaN or infinite coordinate; returns how many were dropped.
    pub fn drop_non_finite(&mut self) -> usize {
        let finite = |p: &Vec3| p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
        // Most scans have none: one pass, no mask.
        if self.points.iter().all(finite) {
            return 0;
        }
        let keep: Vec<bool> = self.points.iter().map(finite).collect();
        self.retain(&keep)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retain_keeps_channels_aligned() {
        let mut c = PointCloud::from_points(vec![
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(f64::NAN, 0.0, 0.0),
            Vec3::new(3.0, 0.0, 0.0),
        ]);
        c.intensity = Some(vec![1.0, 2.0, 3.0]);
        assert_eq!(c.drop_non_finite(), 1);
        assert_eq!(c.intensity, Some(vec![1.0, 3.0]));
        assert_eq!(c.points[1].x, 3.0);
    }
}
