//! `iolite ik`: solve the arm's inverse kinematics for one pose, or a batch from a file or
//! standard input (one JSON object per line out, in input order).

use std::io::{BufRead, Write};
use std::process::ExitCode;

use anyhow::{Context as _, bail};
use iolite_robots::ik::{IkOptions, IkSolution, Target, solve, solve_batch};
use iolite_robots::math::{Vector3, pose_from_wire, pose_to_wire};
use iolite_robots::{Chain, Kinematics, Part};
use serde_json::json;

use crate::cli::IkArgs;

/// The kinematic model of `--version` and `--urdf`.
pub fn model(version: &str, urdf: Option<&str>) -> anyhow::Result<Kinematics> {
    Ok(Kinematics::new(version.parse()?, urdf)?)
}

/// The arm chain of `model`, with the `--dof` mask applied.
pub fn arm_chain(model: &Kinematics, arm: &str, dof: Option<&str>) -> anyhow::Result<Chain> {
    let part: Part = match arm {
        "right" | "right_arm" => Part::RightArm,
        "left" | "left_arm" => Part::LeftArm,
        other => bail!("unknown arm {other:?}: use right or left"),
    };
    let mut chain = model.arm(part)?;
    if let Some(mask) = dof {
        let values: Vec<&str> = mask.split([',', ' ']).filter(|s| !s.is_empty()).collect();
        if values.len() != chain.len() {
            bail!(
                "--dof needs {} values (1 free, 0 locked), got {}",
                chain.len(),
                values.len()
            );
        }
        for (i, v) in values.iter().enumerate() {
            match *v {
                "1" => chain.set_free(i, true),
                "0" => chain.set_free(i, false),
                other => bail!("--dof values are 0 or 1, not {other:?}"),
            };
        }
    }
    Ok(chain)
}

/// A target from `x y z ax ay az theta` (metres, axis-angle radians).
pub fn parse_target(values: &[f64], position_only: bool) -> Result<Target, String> {
    let v: [f64; 7] = values.try_into().map_err(|_| {
        format!(
            "a target is 7 numbers (x y z ax ay az theta), got {}",
            values.len()
        )
    })?;
    if !v.iter().all(|x| x.is_finite()) {
        return Err("the target has a non-finite value".into());
    }
    if position_only {
        return Ok(Target::Position(Vector3::new(v[0], v[1], v[2])));
    }
    pose_from_wire(&v)
        .map(Target::Pose)
        .ok_or_else(|| "the rotation axis is zero with a non-zero angle".into())
}

fn line_numbers(line: &str) -> Result<Vec<f64>, String> {
    line.split_whitespace()
        .map(|w| {
            w.parse::<f64>()
                .map_err(|_| format!("{w:?} is not a number"))
        })
        .collect()
}

/// The start of every solve: the middle of the joint range of each joint, as a neutral pose.
fn neutral(chain: &Chain) -> Vec<f64> {
    chain
        .joints()
        .iter()
        .map(|j| 0.0_f64.clamp(j.min, j.max))
        .collect()
}

fn json_of(s: &IkSolution) -> serde_json::Value {
    let q: Vec<f64> =
        s.q.iter()
            .map(|v| (v.to_degrees() * 1e6).round() / 1e6)
            .collect();
    json!({"ok": s.ok, "q_deg": q, "pos_err": s.pos_err, "ori_err": s.ori_err})
}

/// Runs `iolite ik`.
pub fn run(args: &IkArgs) -> anyhow::Result<ExitCode> {
    let model = model(&args.version, args.urdf.as_deref())?;
    let chain = arm_chain(&model, &args.arm, args.dof.as_deref())?;
    let options = IkOptions::default();
    let q0 = neutral(&chain);
    if let Some(pose) = &args.pose {
        let target = parse_target(pose, args.xyz).map_err(anyhow::Error::msg)?;
        let s = solve(&chain, &target, &q0, &options)?;
        let names: Vec<&str> = chain.joints().iter().map(|j| j.name.as_str()).collect();
        println!(
            "{} {}",
            chain.name(),
            if s.ok {
                "reached"
            } else {
                "NOT reached (closest pose found)"
            }
        );
        for (name, q) in names.iter().zip(&s.q) {
            println!("  {name:<20} {:>10.4} deg", q.to_degrees());
        }
        let w = pose_to_wire(&s.pose);
        println!(
            "  pose  {:.6} {:.6} {:.6}  {:.6} {:.6} {:.6} {:.6}",
            w[0], w[1], w[2], w[3], w[4], w[5], w[6]
        );
        println!(
            "  pos_err {:.3e} m  ori_err {:.3e} rad",
            s.pos_err, s.ori_err
        );
        return Ok(if s.ok {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        });
    }
    let Some(source) = &args.batch else {
        bail!("give --pose x y z ax ay az theta, or --batch FILE (- for standard input)");
    };
    let reader: Box<dyn BufRead> = if source == "-" {
        Box::new(std::io::stdin().lock())
    } else {
        Box::new(std::io::BufReader::new(
            std::fs::File::open(source).with_context(|| format!("cannot open {source}"))?,
        ))
    };
    let mut out = std::io::stdout().lock();
    let mut malformed = 0usize;
    let mut lines = reader.lines().enumerate();
    loop {
        // Solve in chunks, in parallel, writing each chunk in input order.
        let mut parsed: Vec<Result<Target, String>> = Vec::new();
        for (n, line) in lines.by_ref() {
            let line = line.context("reading the batch")?;
            if line.trim().is_empty() || line.trim_start().starts_with('#') {
                continue;
            }
            parsed.push(
                line_numbers(&line)
                    .and_then(|v| parse_target(&v, args.xyz))
                    .map_err(|e| format!("line {}: {e}", n + 1)),
            );
            if parsed.len() == 1024 {
                break;
            }
        }
        if parsed.is_empty() {
            break;
        }
        let good: Vec<Target> = parsed
            .iter()
            .filter_map(|p| p.as_ref().ok().copied())
            .collect();
        let mut solved = solve_batch(&chain, &good, &q0, &options).into_iter();
        for p in parsed {
            let value = match p {
                Ok(_) => match solved.next().expect("one solution per good target") {
                    Ok(s) => json_of(&s),
                    Err(e) => json!({"ok": false, "error": e.to_string()}),
                },
                Err(e) => {
                    malformed += 1;
                    json!({"ok": false, "error": e})
                }
            };
            writeln!(out, "{value}")?;
        }
    }
    out.flush()?;
    if malformed > 0 {
        eprintln!("iolite ik: {malformed} malformed target line(s)");
        return Ok(ExitCode::from(2));
    }
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn targets_are_checked() {
        assert!(
            parse_target(&[0.0; 6], false)
                .unwrap_err()
                .contains("7 numbers")
        );
        assert!(parse_target(&[f64::NAN, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0], false).is_err());
        assert!(
            parse_target(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], false)
                .unwrap_err()
                .contains("axis")
        );
        assert!(matches!(
            parse_target(&[0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0], true),
            Ok(Target::Position(_))
        ));
        assert!(line_numbers("1 2 x").is_err());
        let v2 = model("v2", None).unwrap();
        assert!(arm_chain(&v2, "middle", None).is_err());
        assert!(model("vX", None).is_err());
        assert!(model("v2", Some("iCubNowhere01")).is_err());
        assert!(arm_chain(&v2, "right", Some("1 0")).is_err());
        let c = arm_chain(&v2, "left", Some("0,0,0,1,1,1,1,1,1,1")).unwrap();
        assert_eq!(c.free()[..4], [false, false, false, true]);
    }
}
