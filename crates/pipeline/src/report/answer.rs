//! The report's words: the answer with its verdicts, what would help, the warnings, the
//! inputs.

use super::verdict::{limit, verdicts, Grade, Verdict, COMPONENTS};
use super::ReportSources;
use lidarcal_core::CalibrationResult;
use lidarcal_report::html::{escape, table, table_aligned, Page};
use lidarcal_report::plot::{svg, Mark, Plot, Series};
use lidarcal_report::ReportError;

/// Every result of the run, the reference first in `names`.
pub(super) fn results(s: &ReportSources) -> (Vec<String>, Vec<CalibrationResult>) {
    if let Some(r) = &s.rig {
        (r.lidars.clone(), r.results.clone())
    } else if let Some(r) = &s.snapshot {
        (r.lidars.clone(), r.results.clone())
    } else {
        (Vec::new(), Vec::new())
    }
}

/// The motion's own estimate of `r`'s lidar (the pairwise estimate against the reference).
pub(super) fn motion_of<'a>(
    s: &'a ReportSources,
    r: &CalibrationResult,
) -> Option<&'a CalibrationResult> {
    s.rig
        .as_ref()?
        .pairwise
        .iter()
        .find(|p| p.parent_frame == r.parent_frame && p.child_frame == r.child_frame)
}

fn command(s: &ReportSources) -> Vec<String> {
    if let Some(i) = s.rig.as_ref().and_then(|r| r.inputs.as_ref()) {
        return i.command.clone();
    }
    if let Some(i) = s.snapshot.as_ref().and_then(|r| r.inputs.as_ref()) {
        return i.command.clone();
    }
    Vec::new()
}

fn tf_static(s: &ReportSources) -> bool {
    command(s).iter().any(|a| a == "--tf-static")
}

/// Every lidar's verdicts.
pub(super) fn all_verdicts(s: &ReportSources) -> Vec<(CalibrationResult, Vec<Verdict>)> {
    let tf = tf_static(s);
    results(s)
        .1
        .into_iter()
        .map(|r| {
            let v = verdicts(&r, motion_of(s, &r), (tf, s.snapshot.is_some()));
            (r, v)
        })
        .collect()
}

/// The line under the title.
pub(super) fn lead(s: &ReportSources) -> String {
    let (names, results) = results(s);
    let what = if s.snapshot.is_some() {
        "a parked rig's snapshot"
    } else {
        "a calibration from motion"
    };
    let changed = s
        .rig
        .iter()
        .flat_map(|r| &r.results)
        .filter(|r| r.mount_change.is_some())
        .count();
    let v = all_verdicts(s);
    let weak = v
        .iter()
        .flat_map(|(_, v)| v)
        .filter(|v| v.grade != Grade::Well && v.grade != Grade::Given)
        .count();
    format!(
        "{} lidar(s) against {} ({} in all; {}), from {}. {} {}",
        results.len(),
        escape(names.first().map_or("?", |n| n.as_str())),
        names.len(),
        what,
        escape(&s.run.display().to_string()),
        if weak == 0 {
            "Every component is well determined.".to_string()
        } else {
            format!(
                "{weak} component(s) are weak or not determined by the motion: see each verdict."
            )
        },
        if changed > 0 {
            format!("{changed} mount(s) changed during the recording.")
        } else {
            String::new()
        }
    )
}

fn class(g: Grade) -> &'static str {
    match g {
        Grade::Well | Grade::Given => "good",
        Grade::Weak | Grade::FromMap | Grade::Unstated => "weak",
        Grade::Held => "bad",
    }
}

/// The answer: each extrinsic and clock with its 1-sigma and a verdict per component.
pub(super) fn answer(page: &mut Page, s: &ReportSources) {
    let mut body = String::from("<p>Each lidar's pose in the reference's frame (translation of its origin, roll / pitch / yaw with R = Rz(yaw) Ry(pitch) Rx(roll)), its 1-sigma along the reference's axes, and the clock offset d: a stamp t of the lidar is time t - d on the reference's clock.</p>");
    for (r, verdicts) in all_verdicts(s) {
        body.push_str(&format!(
            "<h3>{} in {}</h3>\n",
            escape(&r.child_frame),
            escape(&r.parent_frame)
        ));
        let value = |c: usize| match c {
            0..=2 => format!("{:+.4} m", r.translation_m[c]),
            3..=5 => format!("{:+.3} deg", r.rotation_rpy_deg[c - 3]),
            _ => format!("{:+.3} ms", 1e3 * r.time_offset_s),
        };
        let sigma = |v: &Verdict| match v.component {
            0..=2 => format!("{:.1} mm", 1e3 * v.std),
            3..=5 => format!("{:.3} deg", v.std),
            _ => format!("{:.3} ms", 1e3 * v.std),
        };
        let rows: Vec<Vec<String>> = verdicts
            .iter()
            .map(|v| {
                let held = v.grade == Grade::Held;
                let unstated = v.grade == Grade::Unstated;
                vec![
                    COMPONENTS[v.component].to_string(),
                    if held {
                        format!("{} (held)", value(v.component))
                    } else {
                        value(v.component)
                    },
                    if held || unstated {
                        "-".into()
                    } else {
                        sigma(v)
                    },
                    format!(
                        "<span class=\"{}\">{}</span>",
                        class(v.grade),
                        escape(&v.words)
                    ),
                ]
            })
            .collect();
        body.push_str(&table_aligned(
            &[
                "component".into(),
                "value".into(),
                "1-sigma".into(),
                "verdict".into(),
            ],
            &rows,
            &[0, 3],
        ));
        let mut clock = Vec::new();
        if let Some(rate) = &r.clock_rate {
            clock.push(if rate.estimated {
                format!(
                    "clock rate {:+.1} ± {:.1} ppm (estimated: the data show one)",
                    rate.rate_ppm, rate.rate_std_ppm
                )
            } else {
                format!(
                    "clock rate: none shown (measured {:+.1} ppm, within its noise of {:.1} ppm)",
                    rate.measured_ppm, rate.rate_std_ppm
                )
            });
        }
        if let Some(j) = &r.clock_jump {
            clock.push(if j.estimated {
                format!(
                    "clock jump {:+.2} ± {:.2} ms at {:.1} s ({:.1}-{:.1} s)",
                    j.size_ms, j.size_std_ms, j.at_s, j.at_range_s[0], j.at_range_s[1]
                )
            } else {
                format!(
                    "clock jump: none shown (the largest, {:+.2} ms at {:.1} s, is within its noise of {:.2} ms)",
                    j.measured_ms, j.at_s, j.size_std_ms
                )
            });
        }
        if let Some(m) = &r.map_refinement {
            clock.push(format!(
                "map refinement: {} of {} keyframes used",
                m.used, m.keyframes
            ));
        }
        if !clock.is_empty() {
            body.push_str(&format!(
                "<p class=\"muted\">{}</p>\n",
                escape(&clock.join("; "))
            ));
        }
        if let Some(c) = &r.mount_change {
            body.push_str(&format!(
                "<p class=\"bad\">The mount changed at {:.1} s ({:.1}-{:.1} s): {}. The values above are the mount after the change; the one before is in the plot of the extrinsic over time and in results.json.</p>\n",
                c.at_s,
                c.at_range_s[0],
                c.at_range_s[1],
                escape(&change_words(c))
            ));
        }
    }
    page.section("answer", "The answer", body);
}

/// A mount change in words: what moved by how much.
pub(super) fn change_words(c: &lidarcal_core::result::MountChangeJson) -> String {
    let t = c.translation_change_m;
    let r = c.rotation_change_deg;
    format!(
        "{} moved; translation by ({:+.1}, {:+.1}, {:+.1}) mm, rotation by ({:+.3}, {:+.3}, {:+.3}) deg about the parent's x, y, z ({:.3} deg in all)",
        if c.moved.is_empty() { "nothing named".to_string() } else { c.moved.join(", ") },
        1e3 * t[0],
        1e3 * t[1],
        1e3 * t[2],
        r[0],
        r[1],
        r[2],
        (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()
    )
}

/// The excitation meter and the motion that would raise the weakest component.
pub(super) fn what_would_help(page: &mut Page, s: &ReportSources) -> Result<(), ReportError> {
    let help = if s.snapshot.is_some() {
        super::verdict::snapshot_help
    } else {
        super::verdict::help
    };
    let all = all_verdicts(s);
    let mut body = String::from("<p>How much of what is needed each component has: the meter is the limit of a well-determined component (1 cm, 0.1 deg, 1 ms) over its std, full at 1 and beyond.</p>");
    let mut rows = Vec::new();
    for (r, vs) in &all {
        let mut row = vec![escape(&r.child_frame)];
        for v in vs {
            let fill = match v.grade {
                Grade::Held | Grade::Unstated => 0.0,
                Grade::Given => 1.0,
                _ => (1.0 / v.ratio.max(1e-9)).min(1.0),
            };
            let cls = if matches!(v.grade, Grade::Held | Grade::Unstated) {
                "meter none"
            } else if fill < 1.0 {
                "meter low"
            } else {
                "meter"
            };
            row.push(format!(
                "<span class=\"{cls}\" style=\"width:{:.0}px\"></span> {:.0}%",
                4.0 + 56.0 * fill,
                100.0 * fill
            ));
        }
        rows.push(row);
    }
    let mut head = vec!["lidar".to_string()];
    head.extend(COMPONENTS.iter().map(|c| c.to_string()));
    body.push_str(&table(&head, &rows));
    // The weakest component over every lidar.
    let weakest = all
        .iter()
        .flat_map(|(r, vs)| vs.iter().map(move |v| (r, v)))
        .filter(|(_, v)| v.grade != Grade::Given && v.grade != Grade::Unstated)
        .max_by(|a, b| {
            let key = |v: &Verdict| {
                if v.grade == Grade::Held {
                    f64::INFINITY
                } else {
                    v.ratio
                }
            };
            key(a.1).total_cmp(&key(b.1))
        });
    if let Some((r, v)) = weakest {
        let name = COMPONENTS[v.component];
        let words = match v.grade {
            Grade::Held => format!(
                "The weakest part is {name} of {}: the motion does not determine it. To determine it, {}.",
                r.child_frame,
                help(v.component)
            ),
            Grade::Weak => format!(
                "The weakest part is {name} of {} (its std is {:.1} times the limit). To raise it, {}.",
                r.child_frame,
                v.ratio,
                help(v.component)
            ),
            _ => format!(
                "Nothing more is needed: every component is well determined. The weakest, {name} of {}, is at {:.0}% of its limit; to raise it further, {}.",
                r.child_frame,
                100.0 * v.ratio,
                help(v.component)
            ),
        };
        body.push_str(&format!(
            "<p><b>What would help.</b> {}</p>\n",
            escape(&words)
        ));
    }
    // The information over the recording: each window's std over the limit.
    if let Some(w) = s
        .rig
        .as_ref()
        .and_then(|r| r.windows.as_ref())
        .filter(|w| w.length_s.is_finite() && !w.lidars.is_empty())
    {
        body.push_str(&format!("<h3>The information over the recording</h3><p>Each {:.1} s window alone: its std of each component over the limit (under 1: that stretch of the recording alone determines it). Where a line rises, the motion there said little about that component.</p><div class=\"grid\">", w.length_s));
        for l in &w.lidars {
            let mut p = Plot::new(
                &format!("{}: std over limit, by window", l.lidar),
                "window centre [s]",
                "std / limit",
                (560, 260),
            );
            for (c, name) in COMPONENTS.iter().enumerate() {
                p.series.push(Series {
                    name: (*name).into(),
                    points: l
                        .windows
                        .iter()
                        .map(|x| (0.5 * (x.start_s + x.end_s), x.std[c] / limit(c)))
                        .collect(),
                    colour: lidarcal_report::colour(c),
                    ..Default::default()
                });
            }
            p.marks.push(Mark {
                at: 1.0,
                vertical: false,
                label: "limit".into(),
                colour: [120, 120, 120],
            });
            body.push_str(&format!("<figure>{}</figure>", svg(&p)?));
        }
        body.push_str("</div>");
    }
    page.section("help", "What would help", body);
    Ok(())
}

/// The warnings, each with what to do (the sentences say it).
pub(super) fn warnings(page: &mut Page, s: &ReportSources) {
    let mut all: Vec<String> = Vec::new();
    if let Some(r) = &s.rig {
        all.extend(r.warnings.iter().cloned());
    }
    if let Some(r) = &s.snapshot {
        all.extend(r.results.iter().flat_map(|x| x.warnings.iter().cloned()));
    }
    if let Some((e, _)) = &s.evaluation {
        all.extend(e.warnings.iter().map(|w| format!("evaluate: {w}")));
    }
    all.dedup();
    let body = if all.is_empty() {
        "<p class=\"good\">No warnings.</p>".to_string()
    } else {
        format!(
            "<ul class=\"warnings\">{}</ul>",
            all.iter()
                .map(|w| format!("<li>{}</li>", escape(w)))
                .collect::<String>()
        )
    };
    page.section("warnings", "Warnings", body);
}

/// The inputs, the config, the version and the command that reproduces the run.
pub(super) fn inputs(page: &mut Page, s: &ReportSources) {
    let mut body = String::new();
    let (lidars, command, config) = if let Some(i) = s.rig.as_ref().and_then(|r| r.inputs.as_ref())
    {
        (
            i.lidars
                .iter()
                .map(|l| {
                    vec![
                        escape(&l.name),
                        escape(&l.kind),
                        escape(&l.path.display().to_string()),
                        escape(l.topic.as_deref().unwrap_or("")),
                    ]
                })
                .collect::<Vec<_>>(),
            i.command.clone(),
            i.config_toml.clone(),
        )
    } else if let Some(i) = s.snapshot.as_ref().and_then(|r| r.inputs.as_ref()) {
        (
            i.scenes
                .iter()
                .flat_map(|(scene, ls)| {
                    ls.iter().map(move |l| {
                        vec![
                            escape(&format!("{} ({scene})", l.name)),
                            escape(&l.kind),
                            escape(&l.path.display().to_string()),
                            escape(l.topic.as_deref().unwrap_or("")),
                        ]
                    })
                })
                .collect(),
            i.command.clone(),
            i.config_toml.clone(),
        )
    } else {
        (Vec::new(), Vec::new(), String::new())
    };
    body.push_str(&table(
        &["lidar".into(), "kind".into(), "path".into(), "topic".into()],
        &lidars,
    ));
    let reproduce =
        if command.is_empty() {
            format!(
            "(made by a library call, as `lidarcal {}` does; the config below is what it ran with)",
            if s.made_by.is_empty() { "demo" } else { &s.made_by }
        )
        } else {
            command
                .iter()
                .map(|a| shell_quote(a))
                .collect::<Vec<_>>()
                .join(" ")
        };
    body.push_str(&format!(
        "<p>lidarcal {} ({}).</p><h3>The command</h3><pre>{}</pre>",
        env!("CARGO_PKG_VERSION"),
        escape(if s.made_by.is_empty() {
            "folder"
        } else {
            &s.made_by
        }),
        escape(&reproduce)
    ));
    if let Some((e, _)) = &s.evaluation {
        body.push_str(&format!(
            "<p>Evaluated with {} candidate(s): {}.</p>",
            e.candidates.len(),
            escape(
                &e.candidates
                    .iter()
                    .map(|c| format!("{} ({})", c.name, c.origin))
                    .collect::<Vec<_>>()
                    .join("; ")
            )
        ));
    }
    body.push_str(&format!(
        "<h3>The config</h3><pre>{}</pre>",
        escape(&config)
    ));
    page.section("inputs", "Inputs, config and version", body);
}

/// An argument as a POSIX shell takes it back.
fn shell_quote(a: &str) -> String {
    let plain = !a.is_empty()
        && a.chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+@%".contains(c));
    if plain {
        a.to_string()
    } else {
        format!("'{}'", a.replace('\'', "'\\''"))
    }
}
