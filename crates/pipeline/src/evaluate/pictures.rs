//! Pictures of the merged map for the report, drawn where the points are in memory: the
//! whole run from above and from the side (every lidar where the run's result puts it), and
//! a close-up of the window where the lidars overlap most, once for every candidate (a
//! horizontal slice seen from above and a vertical slice seen from the side, thin enough that
//! a wall is a line, and two lines where a candidate puts a lidar wrong).

use super::map::MergedMap;
use lidarcal_core::{Trajectory, Vec3};
use lidarcal_evaluate::{Placement, Window};
use lidarcal_report::raster::{frame_of, render, Frame, Layer};
use rustc_hash::FxHashMap;
use serde::{Deserialize, Serialize};

/// Width of the whole-run pictures [px].
const MAP_WIDTH_PX: u32 = 1100;
/// Width of a close-up [px].
const CLOSE_WIDTH_PX: u32 = 760;
/// A close-up's slice is this thick [m]: a wall is a line in it.
const SLICE_M: f64 = 1.0;
/// A close-up spans at most this far from its centre [m] (across, then along).
const CLOSE_HALF_M: f64 = 7.0;
/// The zoomed close-up spans this far from its centre [m].
const ZOOM_HALF_M: f64 = 2.5;
/// Cells of this size [m] decide where two lidars' points meet.
const OVERLAP_CELL_M: f64 = 0.25;

/// One picture, its file name and caption.
#[derive(Clone, Debug)]
pub(crate) struct Picture {
    pub(crate) json: PictureJson,
    pub(crate) png: Vec<u8>,
}

/// A picture as `evaluation.json` lists it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PictureJson {
    /// Its file, beside `evaluation.json`.
    pub file: String,
    /// `map_top`, `map_side`, `close_top`, `close_zoom` or `close_side`.
    pub view: String,
    /// The candidate that placed the lidars.
    pub candidate: String,
    /// What it shows, in words (with its scale).
    pub caption: String,
}

fn picture(
    layers: &[Layer],
    frame: &Frame,
    (file, view, candidate): (String, &str, &str),
    caption: String,
) -> Option<Picture> {
    let p = render(layers, frame).ok()?;
    Some(Picture {
        json: PictureJson {
            file,
            view: view.into(),
            candidate: candidate.into(),
            caption: format!(
                "{caption} 1 px = {:.1} cm; the black bar is {} m.",
                100.0 * p.metres_per_px,
                p.scale_bar_m
            ),
        },
        png: p.png,
    })
}

/// The direction of the most spread of `xy` (unit), for a side view along the run.
fn principal(points: &[Vec3]) -> [f64; 2] {
    let n = points.len().max(1) as f64;
    let (mx, my) = points
        .iter()
        .fold((0.0, 0.0), |(a, b), p| (a + p.x / n, b + p.y / n));
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p.x - mx, p.y - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
    [angle.cos(), angle.sin()]
}

/// The whole run from above and from the side.
pub(crate) fn whole_map(map: &MergedMap, names: &[String]) -> Vec<Picture> {
    let all: Vec<Vec3> = map.points.iter().flatten().copied().collect();
    if all.is_empty() {
        return Vec::new();
    }
    let colour = |j: usize| lidarcal_report::colour(j);
    let who = names.join(", ");
    let top: Vec<Layer> = map
        .points
        .iter()
        .enumerate()
        .map(|(j, pts)| Layer {
            points: pts.iter().map(|p| [p.x, p.y]).collect(),
            colour: colour(j),
        })
        .collect();
    let mut out = Vec::new();
    let frame = frame_of(&top, 0.995, 1.0, MAP_WIDTH_PX, 1400);
    out.extend(picture(
        &top,
        &frame,
        ("map_top.png".into(), "map_top", "final"),
        format!("The merged map of the whole run from above ({who}, each in its colour), every lidar where the result puts it."),
    ));
    let [ux, uy] = principal(&all);
    let side: Vec<Layer> = map
        .points
        .iter()
        .enumerate()
        .map(|(j, pts)| Layer {
            points: pts.iter().map(|p| [p.x * ux + p.y * uy, p.z]).collect(),
            colour: colour(j),
        })
        .collect();
    let frame = frame_of(&side, 0.995, 0.5, MAP_WIDTH_PX, 700);
    out.extend(picture(
        &side,
        &frame,
        ("map_side.png".into(), "map_side", "final"),
        "The same map from the side, along the run's main direction.".into(),
    ));
    out
}

type Cell = (i64, i64, i64);

fn cell(p: &Vec3) -> Cell {
    let s = 1.0 / OVERLAP_CELL_M;
    (
        (p.x * s).floor() as i64,
        (p.y * s).floor() as i64,
        (p.z * s).floor() as i64,
    )
}

/// Where the close-up looks: the window where the most cells hold points of two lidars or
/// more; the height where most of those cells are (the top view's slice), and the middle of
/// the shared cells at that height (in the window's frame).
fn most_overlap(
    reference: &Trajectory,
    windows: &[Window],
    finals: &[Placement],
) -> Option<(usize, Vec3)> {
    let mut best: Option<(usize, Vec<Cell>)> = None;
    for (w, window) in windows.iter().enumerate() {
        let mut owners: FxHashMap<Cell, u32> = FxHashMap::default();
        for (j, placement) in finals.iter().enumerate() {
            for (_, pts) in window.placed(reference, j, placement) {
                for p in &pts {
                    *owners.entry(cell(p)).or_default() |= 1 << j.min(31);
                }
            }
        }
        let shared: Vec<Cell> = owners
            .iter()
            .filter(|(_, m)| m.count_ones() >= 2)
            .map(|(c, _)| *c)
            .collect();
        if shared.len() > best.as_ref().map_or(0, |b| b.1.len()) {
            best = Some((w, shared));
        }
    }
    let (w, shared) = best?;
    // The height (in slices) holding the most shared cells.
    let per_slice = (SLICE_M / OVERLAP_CELL_M).round().max(1.0) as i64;
    let mut heights: FxHashMap<i64, usize> = FxHashMap::default();
    for c in &shared {
        *heights.entry(c.2.div_euclid(per_slice)).or_default() += 1;
    }
    let (&level, _) = heights.iter().max_by_key(|(l, n)| (**n, -**l))?;
    let at: Vec<&Cell> = shared
        .iter()
        .filter(|c| c.2.div_euclid(per_slice) == level)
        .collect();
    let median = |f: &dyn Fn(&Cell) -> i64| {
        let mut v: Vec<i64> = at.iter().map(|c| f(c)).collect();
        v.sort_unstable();
        (v[v.len() / 2] as f64 + 0.5) * OVERLAP_CELL_M
    };
    let z = (level as f64 + 0.5) * per_slice as f64 * OVERLAP_CELL_M;
    Some((w, Vec3::new(median(&|c| c.0), median(&|c| c.1), z)))
}

/// Close-ups of the window where the lidars overlap most, once for each candidate.
pub(crate) fn close_ups(
    reference: &Trajectory,
    windows: &[Window],
    names: &[String],
    candidates: &[(String, Vec<Placement>)],
) -> Vec<Picture> {
    let Some((finals_name, finals)) = candidates.first() else {
        return Vec::new();
    };
    let Some((w, centre)) = most_overlap(reference, windows, finals) else {
        return Vec::new();
    };
    let window = &windows[w];
    let mut out = Vec::new();
    let top_frame = Frame {
        min: [centre.x - CLOSE_HALF_M, centre.y - CLOSE_HALF_M * 0.66],
        max: [centre.x + CLOSE_HALF_M, centre.y + CLOSE_HALF_M * 0.66],
        width_px: CLOSE_WIDTH_PX,
        max_side_px: CLOSE_WIDTH_PX,
    };
    let side_frame = Frame {
        min: [centre.x - CLOSE_HALF_M, centre.z - CLOSE_HALF_M * 0.5],
        max: [centre.x + CLOSE_HALF_M, centre.z + CLOSE_HALF_M * 0.5],
        width_px: CLOSE_WIDTH_PX,
        max_side_px: CLOSE_WIDTH_PX,
    };
    let zoom_frame = Frame {
        min: [centre.x - ZOOM_HALF_M, centre.y - ZOOM_HALF_M * 0.66],
        max: [centre.x + ZOOM_HALF_M, centre.y + ZOOM_HALF_M * 0.66],
        width_px: CLOSE_WIDTH_PX,
        max_side_px: CLOSE_WIDTH_PX,
    };
    debug_assert_eq!(finals_name, "final");
    for (name, placements) in candidates {
        let placed: Vec<Vec<Vec3>> = (0..names.len())
            .map(|j| {
                window
                    .placed(reference, j, &placements[j])
                    .into_iter()
                    .flat_map(|(_, p)| p)
                    .collect()
            })
            .collect();
        let slice = |keep: &dyn Fn(&Vec3) -> bool, uv: &dyn Fn(&Vec3) -> [f64; 2]| -> Vec<Layer> {
            placed
                .iter()
                .enumerate()
                .map(|(j, pts)| Layer {
                    points: pts.iter().filter(|p| keep(p)).map(uv).collect(),
                    colour: lidarcal_report::colour(j),
                })
                .collect()
        };
        let top = slice(&|p| (p.z - centre.z).abs() < 0.5 * SLICE_M, &|p| [p.x, p.y]);
        let side = slice(&|p| (p.y - centre.y).abs() < 0.5 * SLICE_M, &|p| [p.x, p.z]);
        let safe: String = name
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                    c
                } else {
                    '_'
                }
            })
            .collect();
        let when = format!("{:.1} s", window.center_s);
        out.extend(picture(
            &top,
            &top_frame,
            (format!("close_top_{safe}.png"), "close_top", name),
            format!("Where the lidars overlap most (the window at {when}), placed by {name}: a {:.0} cm horizontal slice seen from above, in the reference's frame at that instant. A wall is one line where the lidars agree, two where they do not.", 100.0 * SLICE_M),
        ));
        out.extend(picture(
            &top,
            &zoom_frame,
            (format!("close_zoom_{safe}.png"), "close_zoom", name),
            format!("Closer still, placed by {name}: the middle {:.0} m of the slice above, where a lidar turned by half a degree draws a wall a few metres away twice, centimetres apart.", 2.0 * ZOOM_HALF_M),
        ));
        out.extend(picture(
            &side,
            &side_frame,
            (format!("close_side_{safe}.png"), "close_side", name),
            format!("The same place, placed by {name}: a {:.0} cm vertical slice seen from the side (floor and roof as lines).", 100.0 * SLICE_M),
        ));
    }
    out
}
