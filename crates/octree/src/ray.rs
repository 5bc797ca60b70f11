//! The cells a ray passes through: Amanatides and Woo's 3-D DDA, as OctoMap's
//! `computeRayKeys` walks it (the start cell included, the end cell not; nothing when both
//! are one cell).

use crate::key::{axis_center, key_of, Key};

/// What a ray's walk tells its visitor: the start cell, each step (the axis and its sign)
/// and each cell to visit after it. A visitor that keeps its own address of the current cell
/// (a bit set's word and bit) updates it step by step instead of from the key.
pub trait RayVisitor {
    /// The walk starts in `key` (visited next).
    fn start(&mut self, key: Key);
    /// The walk moved one cell along `axis` (0, 1, 2) by `step` (1 or -1).
    fn step(&mut self, axis: usize, step: i32);
    /// Visit the current cell, `key`.
    fn visit(&mut self, key: Key);
}

/// A closure over each key as a [`RayVisitor`].
struct EachKey<F>(F);

impl<F: FnMut(Key)> RayVisitor for EachKey<F> {
    fn start(&mut self, _: Key) {}
    fn step(&mut self, _: usize, _: i32) {}
    fn visit(&mut self, key: Key) {
        (self.0)(key)
    }
}

/// Visit every cell the segment `origin -> end` passes through before the one holding `end`.
/// Returns `false` (visiting nothing) when either end lies outside the tree.
pub fn for_each_ray_key(
    origin: [f64; 3],
    end: [f64; 3],
    resolution: f64,
    visit: impl FnMut(Key),
) -> bool {
    walk_ray(origin, end, resolution, &mut EachKey(visit))
}

/// [`for_each_ray_key`] with a [`RayVisitor`].
pub fn walk_ray(
    origin: [f64; 3],
    end: [f64; 3],
    resolution: f64,
    visitor: &mut impl RayVisitor,
) -> bool {
    let inv = 1.0 / resolution;
    let (Some(start), Some(stop)) = (key_of(origin, inv), key_of(end, inv)) else {
        return false;
    };
    if start == stop {
        return true;
    }
    visitor.start(start);
    visitor.visit(start);
    let d = [end[0] - origin[0], end[1] - origin[1], end[2] - origin[2]];
    let length = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    // Per axis: the step, the ray's length to the next cell border, and per cell.
    let axis = |i: usize| -> (i32, f64, f64) {
        let dir = d[i] / length;
        if dir != 0.0 {
            let step = if dir > 0.0 { 1 } else { -1 };
            let border = axis_center(start[i], resolution) + f64::from(step) * resolution * 0.5;
            (step, (border - origin[i]) / dir, resolution / dir.abs())
        } else {
            (0, f64::MAX, f64::MAX)
        }
    };
    // Scalars rather than arrays indexed by the stepped axis: the loop is the insertion's
    // inner loop, and an indexed store and load on the stack lengthen every step.
    let (sx, mut tx, dx) = axis(0);
    let (sy, mut ty, dy) = axis(1);
    let (sz, mut tz, dz) = axis(2);
    let (mut cx, mut cy, mut cz) = (
        i32::from(start[0]),
        i32::from(start[1]),
        i32::from(start[2]),
    );
    let (ex, ey, ez) = (i32::from(stop[0]), i32::from(stop[1]), i32::from(stop[2]));
    let inside = |c: i32| (0..=i32::from(u16::MAX)).contains(&c);
    loop {
        let moved = if tx < ty {
            if tx < tz {
                cx += sx;
                tx += dx;
                visitor.step(0, sx);
                cx
            } else {
                cz += sz;
                tz += dz;
                visitor.step(2, sz);
                cz
            }
        } else if ty < tz {
            cy += sy;
            ty += dy;
            visitor.step(1, sy);
            cy
        } else {
            cz += sz;
            tz += dz;
            visitor.step(2, sz);
            cz
        };
        if cx == ex && cy == ey && cz == ez {
            return true;
        }
        // Past the end's length without meeting its cell: rounding along a grazing ray.
        if tx.min(ty).min(tz) > length || !inside(moved) {
            return true;
        }
        visitor.visit([cx as u16, cy as u16, cz as u16]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f64; 3], e: [f64; 3]) -> Vec<Key> {
        let mut v = Vec::new();
        assert!(for_each_ray_key(o, e, 0.1, |k| v.push(k)));
        v
    }

    #[test]
    fn a_ray_along_an_axis_visits_each_cell_before_the_end() {
        let v = ray([0.05, 0.05, 0.05], [1.05, 0.05, 0.05]);
        assert_eq!(v.len(), 10);
        assert_eq!(v[0], [32768, 32768, 32768]);
        assert_eq!(v[9], [32777, 32768, 32768]);
    }

    #[test]
    fn a_diagonal_ray_steps_one_axis_at_a_time_and_stays_connected() {
        let v = ray([0.01, 0.02, 0.03], [2.37, -1.51, 0.88]);
        for w in v.windows(2) {
            let moved: i32 = (0..3)
                .map(|i| (i32::from(w[0][i]) - i32::from(w[1][i])).abs())
                .sum();
            assert_eq!(moved, 1);
        }
        // Every cell of a ray counts about |dx|+|dy|+|dz| steps over the resolution.
        assert!((v.len() as i32 - (24 + 15 + 9)).abs() <= 2, "{}", v.len());
    }

    #[test]
    fn nothing_is_visited_within_one_cell_or_outside_the_tree() {
        assert!(ray([0.01, 0.01, 0.01], [0.02, 0.02, 0.02]).is_empty());
        assert!(!for_each_ray_key([0.0; 3], [1e9, 0.0, 0.0], 0.1, |_| {}));
        assert!(!for_each_ray_key(
            [0.0; 3],
            [f64::NAN, 0.0, 0.0],
            0.1,
            |_| {}
        ));
    }
}
