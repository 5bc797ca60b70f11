//! `lidarcal evaluate`: is a calibration right? An external check whose assumptions differ
//! from the optimiser's (see `lidarcal-evaluate`): a run folder's lidars judged in local
//! windows against each other for every candidate calibration (the run's own, its motion's
//! estimate, its map's, and any the user gives), each difference with a confidence; each
//! metric's curve along each axis; the merged map as OctoMap's `.bt` and a PLY.

mod candidates;
mod json;
mod map;
mod pictures;
mod run;
mod scans;

pub use candidates::{Candidate, CandidateSpec, BUILT_IN};
pub use json::{EvaluationJson, LidarJson};
pub use lidarcal_evaluate::Metric;
pub use pictures::PictureJson;
pub use run::RunKind;

use crate::diagnostics::{Diagnostics, Kind};
use crate::error::PipelineError;
use crate::output::OutputFolder;
use crate::progress::Progress;
use json::{axis_json, CandidateEvalJson, CandidateJson, LoopJson, MapJson, MetricJson};
use lidarcal_core::{Pose, Trajectory};
use lidarcal_evaluate::{
    compare, curves, summarize, Axis, Case, EvaluateParams, Placement, Values, Window,
};
use run::RunRecord;
use std::collections::BTreeMap;
use std::path::PathBuf;

/// What to evaluate.
#[derive(Clone, Debug)]
pub struct EvaluateRequest {
    /// The run folder (`calibrate`'s or `snapshot`'s).
    pub run: PathBuf,
    /// The user's candidates.
    pub candidates: Vec<CandidateSpec>,
    /// Lidars whose input has moved: `(name, new path)`.
    pub moved: Vec<(String, PathBuf)>,
    /// The candidate the sensitivity curves are taken about (`final` when `None`).
    pub sensitivity_about: Option<String>,
    /// The parameters (`None`: the defaults).
    pub params: Option<EvaluateParams>,
}

/// What `evaluate` found.
pub struct Evaluation {
    /// Everything `evaluation.json` holds.
    pub json: EvaluationJson,
    /// The warnings.
    pub diagnostics: Diagnostics,
    map: map::MergedMap,
    pictures: Vec<pictures::Picture>,
}

/// The run's inputs, for the output folder's check that it is none of them.
pub fn run_inputs(run: &std::path::Path) -> Vec<PathBuf> {
    vec![run.to_path_buf()]
}

/// A request checked: the run read (every input where its record or `--lidar` says), every
/// candidate read and found for every lidar, the parameters in bounds. Nothing is written
/// before this succeeds.
pub struct Checked {
    run: RunRecord,
    candidates: Vec<Candidate>,
    about: usize,
    params: EvaluateParams,
}

/// Check `request` (see [`Checked`]).
pub fn check(request: &EvaluateRequest) -> Result<Checked, PipelineError> {
    let run = RunRecord::read(&request.run, &request.moved)?;
    let params = request.params.clone().unwrap_or_default();
    params.validate()?;
    let mut candidates = candidates::built_in(&run);
    if candidates.first().is_none_or(|c| c.name != "final") {
        return Err(PipelineError::Input(format!(
            "{}: the run has no result for every lidar; nothing to evaluate",
            request.run.display()
        )));
    }
    for spec in &request.candidates {
        if candidates.iter().any(|c| c.name == spec.name) {
            return Err(PipelineError::Input(format!(
                "--candidate {}: given twice",
                spec.name
            )));
        }
        candidates.push(candidates::load(spec, &run)?);
    }
    let about_name = request.sensitivity_about.as_deref().unwrap_or("final");
    let about = candidates
        .iter()
        .position(|c| c.name == about_name)
        .ok_or_else(|| {
            PipelineError::Input(format!(
                "--sensitivity-about {about_name}: no such candidate (there are {})",
                candidates
                    .iter()
                    .map(|c| c.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?;
    Ok(Checked {
        run,
        candidates,
        about,
        params,
    })
}

/// Evaluate a checked request: the windows, the metrics, the curves and the merged map.
pub fn evaluate(
    checked: Checked,
    progress: &mut dyn Progress,
) -> Result<Evaluation, PipelineError> {
    let Checked {
        run,
        candidates,
        about,
        params,
    } = checked;
    let mut diagnostics = Diagnostics::default();
    if let Some((lidar, at_s, from_s)) = run.settled_from() {
        diagnostics.push(
            1,
            Kind::EvaluatedAfterChange {
                lidar,
                at_s,
                from_s,
            },
        );
    }
    let finals = placements(&candidates[0], &run);
    let poses: Vec<Pose> = finals.iter().map(|p| p.reference_from_lidar).collect();
    let start = std::time::Instant::now();
    let (reference, windows) = scans::windows(&run, (&params, &poses), &mut diagnostics, progress)?;
    progress.finish("reading the windows' scans", start.elapsed().as_secs_f64());
    let mut lidars = BTreeMap::new();
    for k in 1..run.lidars.len() {
        let setting = Setting {
            run: &run,
            reference: &reference,
            windows: &windows,
            candidates: &candidates,
            about,
            params: &params,
        };
        let stage = format!("evaluating {}", run.lidars[k].name);
        let start = std::time::Instant::now();
        progress.start(&stage, 1);
        if let Some(l) = evaluate_lidar(&setting, k, &finals, &mut diagnostics) {
            lidars.insert(run.lidars[k].name.clone(), l);
        }
        progress.advance(1, 1);
        progress.finish(&stage, start.elapsed().as_secs_f64());
    }
    let start = std::time::Instant::now();
    let map = map::merged_map(
        &run,
        (&reference, &windows),
        &poses,
        (&params, true),
        progress,
    )?;
    progress.finish("the merged map", start.elapsed().as_secs_f64());
    let start = std::time::Instant::now();
    let names: Vec<String> = run.lidars.iter().map(|l| l.name.clone()).collect();
    let mut pictures = pictures::whole_map(&map, &names);
    let placed: Vec<(String, Vec<Placement>)> = candidates
        .iter()
        .take(MAX_CLOSE_UPS)
        .map(|c| (c.name.clone(), placements(c, &run)))
        .collect();
    pictures.extend(pictures::close_ups(&reference, &windows, &names, &placed));
    progress.finish("the pictures", start.elapsed().as_secs_f64());
    let mut json = assemble(
        &run,
        &candidates,
        lidars,
        &map,
        &params,
        windows.len(),
        &diagnostics,
    );
    json.pictures = pictures.iter().map(|p| p.json.clone()).collect();
    Ok(Evaluation {
        json,
        diagnostics,
        map,
        pictures,
    })
}

/// The merged map's pictures of a run folder on its own (`calibrate`'s and `snapshot`'s
/// report, before any `evaluate`): its built-in candidates (`final`, and `motion` and `map`
/// where the run kept them apart: before and after the map refinement), its windows' scans
/// and its map's points, no metric.
pub fn draw_pictures(
    run_dir: &std::path::Path,
    progress: &mut dyn Progress,
) -> Result<Pictures, PipelineError> {
    let run = RunRecord::read(run_dir, &[])?;
    let params = run.config.evaluate.clone();
    let candidates = candidates::built_in(&run);
    let Some(finals) = candidates.first().map(|c| placements(c, &run)) else {
        return Ok(Pictures(Vec::new()));
    };
    let poses: Vec<Pose> = finals.iter().map(|p| p.reference_from_lidar).collect();
    let mut diagnostics = Diagnostics::default();
    let start = std::time::Instant::now();
    let (reference, windows) = scans::windows(&run, (&params, &poses), &mut diagnostics, progress)?;
    let map = map::merged_map(
        &run,
        (&reference, &windows),
        &poses,
        (&params, false),
        progress,
    )?;
    let names: Vec<String> = run.lidars.iter().map(|l| l.name.clone()).collect();
    let mut out = pictures::whole_map(&map, &names);
    let placed: Vec<(String, Vec<Placement>)> = candidates
        .iter()
        .map(|c| (c.name.clone(), placements(c, &run)))
        .collect();
    out.extend(pictures::close_ups(&reference, &windows, &names, &placed));
    progress.finish("the pictures", start.elapsed().as_secs_f64());
    Ok(Pictures(out))
}

/// A run folder's pictures (see [`draw_pictures`]).
pub struct Pictures(Vec<pictures::Picture>);

impl Pictures {
    /// Write them into `dir` as `pictures/NAME.png` with their list, `pictures/pictures.json`
    /// (what the report reads).
    pub fn write(&self, dir: &mut OutputFolder) -> Result<Vec<PathBuf>, PipelineError> {
        let mut files = Vec::new();
        for p in &self.0 {
            files.push(dir.write(&format!("{PICTURES}/{}", p.json.file), &p.png)?);
        }
        let list: Vec<&PictureJson> = self.0.iter().map(|p| &p.json).collect();
        let text = serde_json::to_string_pretty(&list).expect("plain data serialises") + "\n";
        files.push(dir.write(&format!("{PICTURES}/pictures.json"), text.as_bytes())?);
        Ok(files)
    }
}

/// The folder of a run's own pictures.
pub const PICTURES: &str = "pictures";

/// Close-ups are drawn for at most this many candidates (`final` first, in the given order).
const MAX_CLOSE_UPS: usize = 8;

/// What every lidar's evaluation shares.
struct Setting<'a> {
    run: &'a RunRecord,
    reference: &'a Trajectory,
    windows: &'a [Window],
    candidates: &'a [Candidate],
    about: usize,
    params: &'a EvaluateParams,
}

/// Every lidar's placement by candidate `c` (the run's clock offset where `c` gives none).
fn placements(c: &Candidate, run: &RunRecord) -> Vec<Placement> {
    c.lidars
        .iter()
        .zip(&run.lidars)
        .map(|(x, l)| match x {
            None => Placement::at(Pose::identity()),
            Some((pose, offset)) => Placement {
                reference_from_lidar: *pose,
                offset_shift_s: match (offset, l.result.as_ref()) {
                    (Some(d), Some(r)) => d - r.time_offset_s,
                    _ => 0.0,
                },
            },
        })
        .collect()
}

/// The result's stated standard deviation along `axis` (the parent's axes; deg, m, s).
fn stated_std(r: &lidarcal_core::CalibrationResult, axis: Axis) -> f64 {
    match axis {
        Axis::Offset => r.time_offset_std_s,
        _ => {
            let i = axis.index();
            let v = r.covariance_ros[i][i].max(0.0).sqrt();
            if i >= 3 {
                v.to_degrees()
            } else {
                v
            }
        }
    }
}

fn evaluate_lidar(
    s: &Setting,
    k: usize,
    finals: &[Placement],
    diagnostics: &mut Diagnostics,
) -> Option<LidarJson> {
    let name = &s.run.lidars[k].name;
    let case = Case::new(s.reference, s.windows, k, finals, s.params);
    if case.usable_windows() < 3 {
        let kind = Kind::TooFewWindows {
            lidar: name.clone(),
            usable: case.usable_windows(),
            windows: s.windows.len(),
        };
        diagnostics.push(1, kind);
        return None;
    }
    let values: Vec<Vec<Values>> = s
        .candidates
        .iter()
        .map(|c| case.values(&placements(c, s.run)[k]))
        .collect();
    let series =
        |c: usize, m: Metric| -> Vec<Option<f64>> { values[c].iter().map(|v| v.get(m)).collect() };
    let mut cands = BTreeMap::new();
    let mut verdicts = Vec::new();
    for (c, cand) in s.candidates.iter().enumerate() {
        let mut e = CandidateEvalJson {
            metrics: BTreeMap::new(),
            against_final: BTreeMap::new(),
        };
        for m in Metric::ALL {
            if let Some(sum) = summarize(&series(c, m), s.params.bootstrap) {
                e.metrics.insert(m.name().into(), MetricJson::of(&sum, m));
            }
            if c > 0 {
                if let Some(cmp) = compare(&series(c, m), &series(0, m), s.params.bootstrap) {
                    e.against_final.insert(m.name().into(), cmp);
                }
            }
        }
        if c > 0 {
            verdicts.push(verdict(&cand.name, name, &e, &cands["final"]));
        }
        cands.insert(cand.name.clone(), e);
    }
    let axes: Vec<Axis> = match s.run.kind {
        RunKind::Calibrate => Axis::POSE.iter().copied().chain([Axis::Offset]).collect(),
        RunKind::Snapshot => Axis::POSE.to_vec(),
    };
    let about = placements(&s.candidates[s.about], s.run)[k];
    let result = s.run.lidars[k].result.as_ref();
    let mut sensitivity = BTreeMap::new();
    let mut flat = Vec::new();
    for curve in curves(&case, &about, &axes, s.params.bootstrap) {
        let stated = (s.about == 0)
            .then(|| result.map(|r| stated_std(r, curve.axis)))
            .flatten();
        let p2p = &curve.metrics[Metric::PointToPlane as usize];
        let unit = curve.axis.unit();
        let show = |v: f64| match curve.axis {
            Axis::X | Axis::Y | Axis::Z => format!("{:+.1} cm", v * 100.0),
            Axis::Offset => format!("{:+.1} ms", v * 1000.0),
            _ => format!("{v:+.2} deg"),
        };
        if p2p.flat {
            let reach = curve.offsets.last().copied().unwrap_or(0.0);
            flat.push(format!(
                "the map does not pin {} of {name}: point-to-plane is flat within ±{} {unit}",
                curve.axis.name(),
                reach
            ));
        } else if let (Some(min), Some(sd)) = (p2p.minimum, stated) {
            // Beyond 3 sigma of the two together: the result's stated std and the minimum's
            // own (a curve over a few windows is noisy).
            let sd = sd.hypot(p2p.minimum_std.unwrap_or(0.0));
            if min.abs() > 3.0 * sd {
                let kind = Kind::CurveMinimumAway {
                    lidar: name.clone(),
                    axis: curve.axis.name().into(),
                    metric: Metric::PointToPlane.label().into(),
                    minimum: show(min),
                    three_sigma: show(3.0 * sd).trim_start_matches('+').to_string(),
                };
                diagnostics.push(1, kind);
            }
        }
        sensitivity.insert(curve.axis.name().to_string(), axis_json(&curve, stated));
    }
    Some(LidarJson {
        windows_used: case.usable_windows(),
        candidates: cands,
        verdicts,
        sensitivity_about: s.candidates[s.about].name.clone(),
        sensitivity,
        flat,
    })
}

/// The confidence from which a difference is stated as one.
const SURE: f64 = 0.95;
/// A difference under this share of `final`'s value is stated as none, however sure: a
/// tenth of a millimetre on a centimetre is no difference a user acts on.
const ALIKE: f64 = 0.01;

/// A candidate against `final` in words, by the first metric both have (the point-to-plane
/// distance, unless the candidate puts the lidar on none of the others' surfaces), with the
/// other metrics that agree.
fn verdict(cand: &str, lidar: &str, e: &CandidateEvalJson, fin: &CandidateEvalJson) -> String {
    let found = Metric::ALL.iter().find_map(|m| {
        Some((
            *m,
            e.against_final.get(m.name())?,
            e.metrics.get(m.name())?,
            fin.metrics.get(m.name())?,
        ))
    });
    let Some((m, c, a, f)) = found else {
        return format!("{cand} and final cannot be compared for {lidar}: too few windows where both have a value of any metric");
    };
    let missing: Vec<&str> = Metric::ALL
        .iter()
        .filter(|o| fin.metrics.contains_key(o.name()) && !e.metrics.contains_key(o.name()))
        .map(|o| o.label())
        .collect();
    let alike = c.confidence < SURE || c.difference.abs() < ALIKE * f.value.abs();
    let how = if alike {
        "as consistent as"
    } else if c.difference > 0.0 {
        "less consistent than"
    } else {
        "more consistent than"
    };
    let others: Vec<&str> = Metric::ALL
        .iter()
        .filter(|o| **o != m)
        .filter(|o| {
            e.against_final.get(o.name()).is_some_and(|x| {
                x.confidence >= SURE && (x.difference > 0.0) == (c.difference > 0.0)
            })
        })
        .map(|o| o.label())
        .collect();
    let mut out = format!(
        "{cand} is {how} final for {lidar}: {} {} against {}, {} of {} windows agree (confidence {:.0}%)",
        m.label(),
        m.show(a.value),
        m.show(f.value),
        c.windows_agree,
        c.windows,
        100.0 * c.confidence,
    );
    if !others.is_empty() && !alike {
        out.push_str(&format!("; so do {}", others.join(", ")));
    }
    if !missing.is_empty() {
        out.push_str(&format!(
            "; it leaves too few of {lidar}'s points beside the others' for {} (final does not)",
            missing.join(", ")
        ));
    }
    out
}

fn assemble(
    run: &RunRecord,
    candidates: &[Candidate],
    lidars: BTreeMap<String, LidarJson>,
    map: &map::MergedMap,
    params: &EvaluateParams,
    windows: usize,
    diagnostics: &Diagnostics,
) -> EvaluationJson {
    let counts = map.octree.leaf_counts();
    EvaluationJson {
        run: crate::output::resolved(&run.dir),
        made_by: match run.kind {
            RunKind::Calibrate => "calibrate",
            RunKind::Snapshot => "snapshot",
        }
        .into(),
        reference: run.lidars[0].name.clone(),
        windows,
        window_s: params.window_s,
        candidates: candidates
            .iter()
            .map(|c| CandidateJson {
                name: c.name.clone(),
                origin: c.origin.clone(),
            })
            .collect(),
        lidars,
        loop_consistency: run
            .lidars
            .iter()
            .filter_map(|l| {
                let r = l.result.as_ref()?;
                Some((
                    l.name.clone(),
                    LoopJson {
                        rmse_rot_deg: r.loop_consistency.rmse_rot_rad.to_degrees(),
                        rmse_trans_m: r.loop_consistency.rmse_trans_m,
                    },
                ))
            })
            .collect(),
        map: MapJson {
            bt: "map.bt".into(),
            ply: "map.ply".into(),
            resolution_m: params.map_resolution_m,
            scans: run
                .lidars
                .iter()
                .map(|l| l.name.clone())
                .zip(map.scans.iter().copied())
                .collect(),
            leaves: counts.leaves,
            occupied_leaves: counts.occupied,
        },
        warnings: diagnostics.warnings_only().map(|w| w.message()).collect(),
        pictures: Vec::new(),
    }
}

/// Write `evaluation.json`, `sensitivity.csv`, `map.bt`, `map.ply` and the pictures into `dir`, each name
/// after `prefix` (`""`, or a subfolder's `"evaluation/"`).
pub fn write_evaluation(
    dir: &mut OutputFolder,
    e: &Evaluation,
    prefix: &str,
) -> Result<Vec<PathBuf>, PipelineError> {
    let json = serde_json::to_string_pretty(&e.json).expect("plain data serialises") + "\n";
    let mut bt = Vec::new();
    e.map.octree.write_bt(&mut bt).expect("writing to memory");
    Ok([
        dir.write(&format!("{prefix}evaluation.json"), json.as_bytes())?,
        dir.write(
            &format!("{prefix}sensitivity.csv"),
            json::sensitivity_csv(&e.json).as_bytes(),
        )?,
        dir.write(&format!("{prefix}map.bt"), &bt)?,
        dir.write(&format!("{prefix}map.ply"), &map::ply(&e.map))?,
    ]
    .into_iter()
    .chain(
        e.pictures
            .iter()
            .map(|p| dir.write(&format!("{prefix}{}", p.json.file), &p.png))
            .collect::<Result<Vec<_>, _>>()?,
    )
    .collect())
}
