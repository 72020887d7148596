//! `iolite graspa score`: GRASPA's scores of a robot's results folder.
//!
//! # README: `iolite graspa score`
//!
//! ```text
//! iolite graspa score --data DIR [--reach-tol 0.02 0.5] [--calib-tol 0.045 0.8]
//!     [--ori-metric sin|angle] [--region-threshold 0.5] [--count-rule at-least|above]
//!     [--clutter] [--thesis] [--csv FILE [--force]] [--json] [--strict]
//! ```
//!
//! It prints S0 and S1 per board region, then the table of thesis table 4.4 (layout, S_L,
//! object, S0..S5, S_k; S6 too in clutter) in Markdown, the notes on how each file was read,
//! and with `--thesis` every cell that differs from the published iCub table with the rule
//! that gives the data's value. The rules are iolite-graspa's `score` module's.

use std::fmt::Write as _;
use std::path::Path;
use std::process::ExitCode;

use anyhow::{Context as _, bail};
use iolite_graspa::experiment::Experiment;
use iolite_graspa::reaching::{OriMetric, Thresholds};
use iolite_graspa::reference::{compare, thesis_icub};
use iolite_graspa::score::{CountRule, Modality, Report, ScoreOptions, score};
use serde_json::{Value, json};

use crate::cli::GraspaScoreArgs;

/// `YcbMustardBottle` -> `mustard bottle`.
pub fn display_name(object: &str) -> String {
    let mut out = String::new();
    for c in object.trim_start_matches("Ycb").chars() {
        if c.is_uppercase() && !out.is_empty() {
            out.push(' ');
        }
        out.extend(c.to_lowercase());
    }
    out
}

fn cell(v: Option<f64>) -> String {
    v.map_or_else(|| "N/A".to_owned(), |v| format!("{v:.2}"))
}

fn json_num(v: Option<f64>) -> Value {
    v.map_or(Value::Null, |v| json!((v * 1e4).round() / 1e4))
}

/// The score options of the command line.
fn options(args: &GraspaScoreArgs) -> anyhow::Result<ScoreOptions> {
    let metric = match args.ori_metric.as_str() {
        "sin" => OriMetric::Sin,
        "angle" => OriMetric::Angle,
        other => bail!("--ori-metric is sin or angle, not {other:?}"),
    };
    let rule = match args.count_rule.as_str() {
        "at-least" => CountRule::AtLeast,
        "above" => CountRule::Above,
        other => bail!("--count-rule is at-least or above, not {other:?}"),
    };
    let tol = |v: &[f64], what: &str| -> anyhow::Result<Thresholds> {
        let [pos, ori] = v else {
            bail!("{what} takes two numbers, POS (m) and ORI");
        };
        Ok(Thresholds {
            pos: *pos,
            ori: *ori,
            metric,
        })
    };
    Ok(ScoreOptions {
        reach: tol(&args.reach_tol, "--reach-tol")?,
        calib: tol(&args.calib_tol, "--calib-tol")?,
        region_threshold: args.region_threshold,
        rule,
        modality: if args.clutter {
            Modality::Clutter
        } else {
            Modality::Isolation
        },
    })
}

/// The header and rows of the summary table (thesis table 4.4's columns; S6 in clutter).
pub fn table_rows(report: &Report, clutter: bool) -> (Vec<&'static str>, Vec<Vec<String>>) {
    let mut header = vec![
        "layout", "S_L", "object", "S0", "S1", "S2", "S3", "S4", "S5",
    ];
    if clutter {
        header.push("S6");
    }
    header.push("S_k");
    let mut rows = Vec::new();
    for l in &report.layouts {
        for (i, o) in l.objects.iter().enumerate() {
            let mut row = vec![
                l.layout.to_string(),
                if i == 0 { cell(l.s_l) } else { String::new() },
                display_name(&o.name),
                cell(o.s0),
                cell(o.s1),
                cell(Some(o.s2)),
                cell(o.s3),
                cell(o.s4),
                cell(o.s5),
            ];
            if clutter {
                row.push(cell(o.s6));
            }
            row.push(cell(o.s_k()));
            rows.push(row);
        }
    }
    (header, rows)
}

fn markdown(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut out = format!("| {} |\n", header.join(" | "));
    out += &format!("|{}\n", "---|".repeat(header.len()));
    for r in rows {
        out += &format!("| {} |\n", r.join(" | "));
    }
    out
}

fn write_new(path: &Path, text: &str, force: bool) -> anyhow::Result<()> {
    let mut file = if force {
        std::fs::File::create(path)
    } else {
        std::fs::File::create_new(path)
    }
    .with_context(|| {
        if path.exists() && !force {
            format!(
                "{} exists: give another file, or --force to overwrite it",
                path.display()
            )
        } else {
            format!("cannot create {}", path.display())
        }
    })?;
    std::io::Write::write_all(&mut file, text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Runs `iolite graspa score`.
pub fn run(args: &GraspaScoreArgs) -> anyhow::Result<ExitCode> {
    let opts = options(args)?;
    if let Some(p) = &args.csv
        && p.exists()
        && !args.force
    {
        bail!(
            "{} exists: give another --csv, or --force to overwrite it",
            p.display()
        );
    }
    let exp = Experiment::read(&args.data, !args.strict)?;
    let report = score(&exp, &opts)?;
    let clutter = opts.modality == Modality::Clutter;

    let mut out = String::new();
    writeln!(
        out,
        "GRASPA scores of {} ({}; reach {} m / {} {}, calibration {} m / {} {}; counted when S0 and S1 {} {})",
        args.data.display(),
        opts.modality.word(),
        opts.reach.pos,
        opts.reach.ori,
        opts.reach.metric.word(),
        opts.calib.pos,
        opts.calib.ori,
        opts.calib.metric.word(),
        if opts.rule == CountRule::AtLeast {
            ">="
        } else {
            ">"
        },
        opts.region_threshold,
    )?;
    writeln!(out)?;
    writeln!(out, "| region | S0 | reached | S1 | seen |")?;
    writeln!(out, "|---|---|---|---|---|")?;
    for r in 1..=6 {
        writeln!(
            out,
            "| R{r} | {} | {}/{} | {} | {}/{} |",
            cell(report.s0.score(r)),
            report.s0.reached[r - 1],
            report.s0.poses[r - 1],
            cell(report.s1.score(r)),
            report.s1.reached[r - 1],
            report.s1.poses[r - 1],
        )?;
    }
    writeln!(out)?;
    let (header, rows) = table_rows(&report, clutter);
    out += &markdown(&header, &rows);
    for l in &report.layouts {
        writeln!(
            out,
            "layout {}: S_L {} ({}); by the other counting rule {}{}",
            l.layout,
            cell(l.s_l),
            {
                let counted: Vec<String> = l
                    .objects
                    .iter()
                    .filter(|o| o.s_k().is_some())
                    .map(|o| display_name(&o.name))
                    .collect();
                format!("{} counted: {}", counted.len(), counted.join(", "))
            },
            cell(l.s_l_other_rule),
            if l.missing.is_empty() {
                String::new()
            } else {
                format!(
                    "; no grasp file for {}",
                    l.missing
                        .iter()
                        .map(|m| display_name(m))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            }
        )?;
    }
    for n in &report.notes {
        writeln!(out, "note: {n}")?;
    }
    let comparison = args.thesis.then(|| compare(&report, &thesis_icub()));
    if let Some(c) = &comparison {
        writeln!(out)?;
        writeln!(
            out,
            "thesis table 4.4: {} of {} cells agree to two decimals; the others:",
            c.agreed, c.cells
        )?;
        writeln!(
            out,
            "| layout | object | column | thesis | data | the data's value is |"
        )?;
        writeln!(out, "|---|---|---|---|---|---|")?;
        for d in &c.disagreements {
            writeln!(
                out,
                "| {} | {} | {} | {} | {} | {} |",
                d.layout,
                if d.object.is_empty() {
                    "-".to_owned()
                } else {
                    display_name(&d.object)
                },
                d.column,
                cell(d.published),
                cell(d.data),
                d.why
            )?;
        }
    }
    if let Some(p) = &args.csv {
        let mut csv = header.join(",") + "\n";
        for r in &rows {
            csv += &(r.join(",") + "\n");
        }
        write_new(p, &csv, args.force)?;
        writeln!(out, "table: {}", p.display())?;
    }
    print!("{out}");
    if args.json {
        let layouts: Vec<Value> = report
            .layouts
            .iter()
            .map(|l| {
                let objects: Vec<Value> = l
                    .objects
                    .iter()
                    .map(|o| {
                        json!({
                            "name": display_name(&o.name),
                            "id": o.name,
                            "region": o.region,
                            "S0": json_num(o.s0), "S1": json_num(o.s1), "S2": o.s2,
                            "S3": json_num(o.s3), "S4": json_num(o.s4), "S5": json_num(o.s5),
                            "S6": json_num(o.s6), "S_k": json_num(o.s_k()),
                            "trial_score": json_num(o.trial_score),
                            "counted": o.counted.is_ok(),
                            "why_not": o.counted.as_ref().err(),
                            "trials": o.trials,
                        })
                    })
                    .collect();
                json!({"layout": l.layout, "S_L": json_num(l.s_l),
                       "S_L_other_rule": json_num(l.s_l_other_rule),
                       "objects": objects, "missing": l.missing})
            })
            .collect();
        let regions = |r: &iolite_graspa::score::RegionScores| -> Vec<Value> {
            (1..=6).map(|k| json_num(r.score(k))).collect()
        };
        let mut j = json!({
            "layouts": layouts,
            "S0": regions(&report.s0),
            "S1": regions(&report.s1),
            "modality": opts.modality.word(),
            "count_rule": args.count_rule,
            "reach_tol": [opts.reach.pos, opts.reach.ori],
            "calib_tol": [opts.calib.pos, opts.calib.ori],
            "notes": report.notes.len(),
        });
        if let Some(c) = &comparison {
            j["thesis"] = json!({"cells": c.cells, "agreed": c.agreed,
                "disagreements": c.disagreements.iter().map(|d| json!({
                    "layout": d.layout, "object": d.object, "column": d.column,
                    "thesis": json_num(d.published), "data": json_num(d.data), "why": d.why,
                })).collect::<Vec<_>>()});
        }
        println!("{j}");
    }
    Ok(ExitCode::SUCCESS)
}
