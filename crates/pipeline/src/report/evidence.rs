//! The report's evidence: the merged map's pictures, the evaluate table and sensitivity
//! curves, the extrinsic over time, the clock, the motion pairs' residuals, and the seed's
//! loop-consistency table.

use super::answer::{change_words, results};
use super::verdict::COMPONENTS;
use super::ReportSources;
use crate::evaluate::Metric;
use lidarcal_report::html::{escape, png_data_uri, table, Page};
use lidarcal_report::plot::{svg, Mark, Plot, Series};
use lidarcal_report::ReportError;

const BLUE: [u8; 3] = [31, 119, 180];
const RED: [u8; 3] = [214, 39, 40];
const GREY: [u8; 3] = [120, 120, 120];
const ORANGE: [u8; 3] = [255, 127, 14];

/// Every evidence section.
pub(super) fn sections(page: &mut Page, s: &ReportSources) -> Result<(), ReportError> {
    map_pictures(page, s);
    evaluate_table(page, s)?;
    over_time(page, s)?;
    clock(page, s)?;
    residuals(page, s)?;
    loop_table(page, s);
    Ok(())
}

fn figure(img: &str, caption: &str) -> String {
    format!(
        "<figure>{img}<figcaption>{}</figcaption></figure>",
        escape(caption)
    )
}

fn map_pictures(page: &mut Page, s: &ReportSources) {
    let mut body = String::new();
    let pictures = match &s.evaluation {
        Some((_, p)) => p,
        None => &s.pictures,
    };
    if pictures.is_empty() {
        body.push_str(&format!(
            "<p>No pictures of the merged map: the run's scans could not be read again (a run from trajectories alone has none; the warnings say why otherwise). <code>lidarcal evaluate --run {}</code> draws them where the scans are (and scores the calibration against any other), and <code>lidarcal report</code> on its folder shows them here.</p>",
            escape(&s.run.display().to_string())
        ));
        page.section("map", "The merged map", body);
        return;
    }
    let (names, _) = results(s);
    body.push_str("<p>Every lidar's points in its colour: ");
    body.push_str(
        &names
            .iter()
            .enumerate()
            .map(|(j, n)| {
                let c = lidarcal_report::colour(j);
                format!(
                    "<b style=\"color:rgb({},{},{})\">{}</b>",
                    c[0],
                    c[1],
                    c[2],
                    escape(n)
                )
            })
            .collect::<Vec<_>>()
            .join(", "),
    );
    body.push_str(". Where the lidars agree a wall is one thin line; a lidar placed wrong draws it twice, or smeared.</p>");
    let img = |png: &[u8], alt: &str| {
        format!(
            "<img class=\"map\" alt=\"{}\" src=\"{}\">",
            escape(alt),
            png_data_uri(png)
        )
    };
    for view in ["map_top", "map_side"] {
        for (p, png) in pictures.iter().filter(|(p, _)| p.view == view) {
            body.push_str(&figure(&img(png, &p.view), &p.caption));
        }
    }
    for view in ["close_top", "close_zoom", "close_side"] {
        body.push_str("<div class=\"grid\">");
        for (p, png) in pictures.iter().filter(|(p, _)| p.view == view) {
            body.push_str(&format!(
                "<figure><figcaption><b>{}</b></figcaption>{}<figcaption>{}</figcaption></figure>",
                escape(&p.candidate),
                img(png, &format!("{} {}", p.view, p.candidate)),
                escape(&p.caption)
            ));
        }
        body.push_str("</div>");
    }
    page.section("map", "The merged map", body);
}

fn evaluate_table(page: &mut Page, s: &ReportSources) -> Result<(), ReportError> {
    let mut body = String::new();
    let Some((e, _)) = &s.evaluation else {
        body.push_str("<p>Not evaluated: <code>lidarcal evaluate</code> judges the merged map in local windows with assumptions of its own (point-to-plane distance across lidars, free-space conflict in an octree of their rays, CorAl, map entropy, plane variance), for this result and any other calibration.</p>");
        page.section("evaluate", "Is it consistent? (evaluate)", body);
        return Ok(());
    };
    body.push_str(&format!(
        "<p>{} windows of {} s along the run, each lidar against the others where each candidate puts it; lower is more consistent for every metric but CorAl's gain. Each value is the mean over the windows ± its bootstrap std; beside it, the difference to <b>final</b> and the confidence that it is one.</p>",
        e.windows, e.window_s
    ));
    for (lidar, l) in &e.lidars {
        body.push_str(&format!(
            "<h3>{} ({} windows)</h3>",
            escape(lidar),
            l.windows_used
        ));
        let names: Vec<&String> = l.candidates.keys().collect();
        let mut head = vec!["metric".to_string()];
        head.extend(names.iter().map(|n| escape(n)));
        let rows: Vec<Vec<String>> = Metric::ALL
            .iter()
            .map(|m| {
                let mut row = vec![m.label().to_string()];
                for n in &names {
                    let c = &l.candidates[*n];
                    let cell = match c.metrics.get(m.name()) {
                        None => "-".into(),
                        Some(v) => {
                            let mut t = format!("{} ± {}", m.show(v.value), m.show(v.std));
                            if let Some(d) = c.against_final.get(m.name()) {
                                t.push_str(&format!(
                                    "<br><span class=\"muted\">{}{} ({:.0}%)</span>",
                                    if d.difference >= 0.0 { "+" } else { "-" },
                                    m.show(d.difference.abs()),
                                    100.0 * d.confidence
                                ));
                            }
                            t
                        }
                    };
                    row.push(cell);
                }
                row
            })
            .collect();
        body.push_str(&table(&head, &rows));
        body.push_str(&format!(
            "<ul>{}</ul>",
            l.verdicts
                .iter()
                .chain(&l.flat)
                .map(|v| format!("<li>{}</li>", escape(v)))
                .collect::<String>()
        ));
        body.push_str(&format!("<p>Sensitivity: the point-to-plane distance as {} is moved along each axis of the reference (about {}), ± its bootstrap std; the grey lines are the result's stated ±1 sigma. A sharp valley at 0 pins the axis; a flat curve does not.</p><div class=\"grid\">", escape(lidar), escape(&l.sensitivity_about)));
        for axis in ["x", "y", "z", "roll", "pitch", "yaw", "offset"] {
            if let Some(p) = sensitivity_plot(lidar, l, axis) {
                body.push_str(&format!("<figure>{}</figure>", svg(&p)?));
            }
        }
        body.push_str("</div>");
    }
    page.section("evaluate", "Is it consistent? (evaluate)", body);
    Ok(())
}

/// The point-to-plane curve of `lidar` along `axis` (absent where evaluate has none).
fn sensitivity_plot(lidar: &str, l: &crate::evaluate::LidarJson, axis: &str) -> Option<Plot> {
    let a = l.sensitivity.get(axis)?;
    let c = a.metrics.get(Metric::PointToPlane.name())?;
    let scale = |v: f64| match a.unit.as_str() {
        "m" => 100.0 * v,
        "s" => 1e3 * v,
        _ => v,
    };
    let unit = match a.unit.as_str() {
        "m" => "cm",
        "s" => "ms",
        u => u,
    };
    let mut p = Plot::new(
        &format!("{lidar}: {axis}"),
        &format!("move [{unit}]"),
        "point-to-plane [mm]",
        (300, 210),
    );
    let pts: Vec<(f64, f64)> = a
        .offsets
        .iter()
        .zip(&c.values)
        .map(|(o, v)| (scale(*o), v.map_or(f64::NAN, |v| 1e3 * v)))
        .collect();
    let band = a
        .offsets
        .iter()
        .zip(c.values.iter().zip(&c.std))
        .filter_map(|(o, (v, sd))| {
            let (v, sd) = ((*v)?, (*sd)?);
            Some((scale(*o), 1e3 * (v - sd), 1e3 * (v + sd)))
        })
        .collect();
    p.series.push(Series {
        points: pts,
        band,
        colour: BLUE,
        ..Default::default()
    });
    if let Some(sd) = a.stated_std {
        for sign in [-1.0, 1.0] {
            p.marks.push(Mark {
                at: sign * scale(sd),
                vertical: true,
                label: String::new(),
                colour: GREY,
            });
        }
    }
    if let Some(m) = c.minimum {
        p.marks.push(Mark {
            at: scale(m),
            vertical: true,
            label: String::new(),
            colour: RED,
        });
    }
    Some(p)
}

fn over_time(page: &mut Page, s: &ReportSources) -> Result<(), ReportError> {
    let mut body = String::new();
    let windows = s
        .rig
        .as_ref()
        .and_then(|r| r.windows.as_ref())
        .filter(|w| w.length_s.is_finite() && !w.lidars.is_empty());
    let Some(w) = windows else {
        body.push_str("<p>No windows: the extrinsic over time is estimated by <code>calibrate</code> on a recording long enough for windows that each determine what the whole run does (not for a snapshot, nor with <code>--window off</code>; the warnings say why where it was tried).</p>");
        page.section("over-time", "The extrinsic over time", body);
        return Ok(());
    };
    body.push_str(&format!("<p>Each lidar's extrinsic and clock offset fitted on {:.1} s windows {:.1} s apart ({}), ±1 sigma; the grey line is the whole run's result. A change of the mount is a red line where it happened, with the mount before and after.</p>", w.length_s, w.step_s, if w.auto { "length chosen from the data" } else { "length as given" }));
    let (_, results) = results(s);
    for l in &w.lidars {
        let r = results.iter().find(|r| r.child_frame == l.lidar);
        let change = r.and_then(|r| r.mount_change.as_ref());
        body.push_str(&format!("<h3>{}</h3>", escape(&l.lidar)));
        body.push_str(&mount_words(l, change));
        body.push_str("<div class=\"grid\">");
        for (c, name) in COMPONENTS.iter().enumerate() {
            let value = |x: &lidarcal_core::result::SpanEstimateJson| match c {
                0..=2 => 1e3 * x.translation_m[c],
                3..=5 => x.rotation_rpy_deg[c - 3],
                _ => 1e3 * x.time_offset_s,
            };
            let sd = |x: &lidarcal_core::result::SpanEstimateJson| match c {
                0..=2 | 6 => 1e3 * x.std[c],
                _ => x.std[c],
            };
            let unit = match c {
                0..=2 => "mm",
                3..=5 => "deg",
                _ => "ms",
            };
            let mut p = Plot::new(
                &format!("{}: {name}", l.lidar),
                "window centre [s]",
                &format!("{name} [{unit}]"),
                (370, 220),
            );
            let mid = |x: &lidarcal_core::result::SpanEstimateJson| 0.5 * (x.start_s + x.end_s);
            p.series.push(Series {
                points: l.windows.iter().map(|x| (mid(x), value(x))).collect(),
                band: l
                    .windows
                    .iter()
                    .map(|x| (mid(x), value(x) - sd(x), value(x) + sd(x)))
                    .collect(),
                colour: BLUE,
                ..Default::default()
            });
            if let Some(r) = r {
                let whole = match c {
                    0..=2 => 1e3 * r.translation_m[c],
                    3..=5 => r.rotation_rpy_deg[c - 3],
                    _ => 1e3 * r.time_offset_s,
                };
                p.marks.push(Mark {
                    at: whole,
                    vertical: false,
                    label: String::new(),
                    colour: GREY,
                });
            }
            if let Some(ch) = change {
                p.marks.push(Mark {
                    at: ch.at_s,
                    vertical: true,
                    label: "change".into(),
                    colour: RED,
                });
                for (span, col) in [(&ch.before, ORANGE), (&ch.after, RED)] {
                    p.series.push(Series {
                        points: vec![(span.start_s, value(span)), (span.end_s, value(span))],
                        colour: col,
                        ..Default::default()
                    });
                }
            }
            body.push_str(&format!("<figure>{}</figure>", svg(&p)?));
        }
        body.push_str("</div>");
    }
    page.section("over-time", "The extrinsic over time", body);
    Ok(())
}

/// Whether the mount of `l` changed, or the smallest step it would have found, in words.
fn mount_words(
    l: &crate::rig::window::json::LidarWindowsJson,
    change: Option<&lidarcal_core::result::MountChangeJson>,
) -> String {
    match (change, &l.test) {
        (Some(c), _) => format!(
            "<p class=\"bad\">The mount changed at {:.1} s ({:.1}-{:.1} s): {}.</p>",
            c.at_s,
            c.at_range_s[0],
            c.at_range_s[1],
            escape(&change_words(c))
        ),
        (None, Some(t)) => {
            let tr: Vec<String> = t
                .detectable_translation_m
                .iter()
                .zip(["x", "y", "z"])
                .map(|(v, a)| v.map_or(format!("{a} -"), |v| format!("{a} {:.1} mm", 1e3 * v)))
                .collect();
            let rot: Vec<String> = t
                .detectable_rotation_deg
                .iter()
                .zip(["x", "y", "z"])
                .map(|(v, a)| v.map_or(format!("{a} -"), |v| format!("{a} {v:.2} deg")))
                .collect();
            format!(
                "<p class=\"good\">The mount stayed put over {} windows (test {:.1} against a threshold of {:.1}). A step of {} or {} would have been found for a change between {:.0} and {:.0} s (the parent's axes).</p>",
                l.windows.len(),
                t.statistic,
                t.threshold,
                rot.join(", "),
                tr.join(", "),
                t.detectable_within_s[0],
                t.detectable_within_s[1]
            )
        }
        (None, None) => "<p>Too little evidence for the change test.</p>".into(),
    }
}

fn clock(page: &mut Page, s: &ReportSources) -> Result<(), ReportError> {
    let mut body = String::from("<p>The angular speeds of the two lidars, correlated at every lag about the offset found: a single sharp peak is a clock offset the motion pins (the red line is the result). A second peak nearly as high means a repeating motion. Beside it, the offset fitted on each window: a step is a clock that jumped, a slope a clock that runs at another rate.</p>");
    let Some(rig) = &s.rig else {
        body.push_str("<p>A snapshot has no clock to estimate.</p>");
        page.section("clock", "The clock", body);
        return Ok(());
    };
    body.push_str("<div class=\"grid\">");
    for e in &rig.evidence {
        if let Some(c) = &e.correlation {
            let mut p = Plot::new(
                &format!(
                    "{} against {}: angular-speed correlation",
                    e.lidar, e.parent
                ),
                "clock offset [ms]",
                "correlation",
                (560, 260),
            );
            p.series.push(Series {
                points: c
                    .offset_s
                    .iter()
                    .zip(&c.correlation)
                    .map(|(o, v)| (1e3 * o, *v))
                    .collect(),
                colour: BLUE,
                ..Default::default()
            });
            p.marks.push(Mark {
                at: 1e3 * c.result_s,
                vertical: true,
                label: format!("result {:+.2} ms", 1e3 * c.result_s),
                colour: RED,
            });
            body.push_str(&format!("<figure>{}</figure>", svg(&p)?));
        }
        if let Some(l) = rig
            .windows
            .as_ref()
            .and_then(|w| w.lidars.iter().find(|l| l.lidar == e.lidar))
        {
            let mut p = Plot::new(
                &format!("{}: clock offset by window", e.lidar),
                "window centre [s]",
                "offset [ms]",
                (560, 260),
            );
            p.series.push(Series {
                points: l
                    .windows
                    .iter()
                    .map(|x| (0.5 * (x.start_s + x.end_s), 1e3 * x.time_offset_s))
                    .collect(),
                band: l
                    .windows
                    .iter()
                    .map(|x| {
                        let (m, sd) = (1e3 * x.time_offset_s, 1e3 * x.std[6]);
                        (0.5 * (x.start_s + x.end_s), m - sd, m + sd)
                    })
                    .collect(),
                colour: BLUE,
                ..Default::default()
            });
            if let Some(r) = rig.results.iter().find(|r| r.child_frame == e.lidar) {
                p.marks.push(Mark {
                    at: 1e3 * r.time_offset_s,
                    vertical: false,
                    label: "result".into(),
                    colour: GREY,
                });
                if let Some(j) = r.clock_jump.as_ref().filter(|j| j.estimated) {
                    p.marks.push(Mark {
                        at: j.at_s,
                        vertical: true,
                        label: format!("jump {:+.1} ms", j.size_ms),
                        colour: RED,
                    });
                }
            }
            body.push_str(&format!("<figure>{}</figure>", svg(&p)?));
        }
    }
    body.push_str("</div>");
    page.section("clock", "The clock", body);
    Ok(())
}

fn residuals(page: &mut Page, s: &ReportSources) -> Result<(), ReportError> {
    let mut body = String::from("<p>Each motion pair's hand-eye residual at the pair's estimate (the loop A X = X B left open), over the recording: a stretch of large residuals is a stretch where the odometry slipped, the mount moved or the clock was off.</p>");
    let Some(rig) = &s.rig else {
        body.push_str("<p>A snapshot has no motion pairs.</p>");
        page.section("residuals", "The motion pairs' residuals", body);
        return Ok(());
    };
    body.push_str("<div class=\"grid\">");
    for e in &rig.evidence {
        let r = &e.residuals;
        for (what, unit, values) in [
            ("rotation", "deg", &r.rotation_deg),
            ("translation", "mm", &r.translation_mm),
        ] {
            let mut p = Plot::new(
                &format!("{}: {what} residual", e.lidar),
                "pair's middle [s]",
                &format!("{what} [{unit}]"),
                (560, 240),
            );
            p.series.push(Series {
                points: r.t_s.iter().copied().zip(values.iter().copied()).collect(),
                colour: BLUE,
                dots: true,
                ..Default::default()
            });
            body.push_str(&format!("<figure>{}</figure>", svg(&p)?));
        }
    }
    body.push_str("</div>");
    page.section("residuals", "The motion pairs' residuals", body);
    Ok(())
}

fn loop_table(page: &mut Page, s: &ReportSources) {
    let (_, results) = results(s);
    let rows: Vec<Vec<String>> = results
        .iter()
        .map(|r| {
            let l = &r.loop_consistency;
            vec![
                escape(&r.child_frame),
                format!("{:.4}", l.initial.rmse_rot_rad.to_degrees()),
                format!("{:.4}", l.rmse_rot_rad.to_degrees()),
                format!("{:.2}", 1e3 * l.initial.rmse_trans_m),
                format!("{:.2}", 1e3 * l.rmse_trans_m),
                format!("{:.4}", l.weighted_rmse_rot.to_degrees()),
                format!("{:.2}", 1e3 * l.weighted_rmse_trans),
                r.pairs.used.to_string(),
            ]
        })
        .collect();
    let body = format!(
        "<p>The seed's table: the root-mean-square of the loop residual B X A<sup>-1</sup> against X over the motion pairs, at the initial guess and at the result, unweighted and weighted by each pair's inverse variance.</p>{}",
        table(
            &[
                "lidar".into(),
                "rotation, initial [deg]".into(),
                "rotation, final [deg]".into(),
                "translation, initial [mm]".into(),
                "translation, final [mm]".into(),
                "rotation, weighted [deg]".into(),
                "translation, weighted [mm]".into(),
                "pairs".into(),
            ],
            &rows
        )
    );
    page.section("loop", "Loop consistency", body);
}
