//! Published GRASPA results to compare a score with: thesis table 4.4, the real iCub with the
//! superquadric cardinal-points planner (`graspa/data/thesis_icub_table.csv`), and the
//! comparison itself, cell by cell, each disagreement with the rule that gives the data's
//! value.

use crate::score::{LayoutScore, ObjectScore, Report};

/// The columns compared, in table order.
pub const COLUMNS: [&str; 8] = ["S_L", "S0", "S1", "S2", "S3", "S4", "S5", "S_k"];

/// One object's published row (`None`: N/A).
#[derive(Debug, Clone, PartialEq)]
pub struct ReferenceRow {
    /// 0, 1 or 2.
    pub layout: u32,
    /// The layout's name of the object (`YcbBanana`).
    pub object: String,
    /// S_L, S0, S1, S2, S3, S4, S5, S_k.
    pub values: [Option<f64>; 8],
}

/// Thesis table 4.4 (Bottarel, "Where's my mesh?", 2021): the real iCub in isolation,
/// thresholds 0.02 m / 0.5 and 0.045 m / 0.8, T = 5.
pub fn thesis_icub() -> Vec<ReferenceRow> {
    include_str!("../data/thesis_icub_table.csv")
        .lines()
        .skip(1)
        .filter_map(|line| {
            let f: Vec<&str> = line.split(',').map(str::trim).collect();
            let [layout, object, rest @ ..] = f.as_slice() else {
                return None;
            };
            let values: [Option<f64>; 8] =
                std::array::from_fn(|i| rest.get(i).and_then(|v| v.parse().ok()));
            Some(ReferenceRow {
                layout: layout.parse().ok()?,
                object: (*object).to_owned(),
                values,
            })
        })
        .collect()
}

/// A cell where the data and the published table differ.
#[derive(Debug, Clone, PartialEq)]
pub struct Disagreement {
    /// 0, 1 or 2.
    pub layout: u32,
    /// The object (`YcbBanana`), empty for S_L.
    pub object: String,
    /// The column (`S4`).
    pub column: &'static str,
    /// The published value (`None`: N/A or no row).
    pub published: Option<f64>,
    /// The data's value (`None`: N/A or no grasp file).
    pub data: Option<f64>,
    /// The rule that gives the data's value, and what the published one would need.
    pub why: String,
}

/// The cell-by-cell comparison of a report with a published table.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Cells compared.
    pub cells: usize,
    /// Cells that agree to the table's two decimals.
    pub agreed: usize,
    /// The others.
    pub disagreements: Vec<Disagreement>,
}

/// Whether `data` prints as `published` at two decimals (half a unit of the last digit, with
/// room for the table's own rounding).
fn agrees(published: Option<f64>, data: Option<f64>) -> bool {
    match (published, data) {
        (None, None) => true,
        (Some(p), Some(d)) => (p - d).abs() <= 0.0051,
        _ => false,
    }
}

fn cells(o: &ObjectScore, l: &LayoutScore) -> [Option<f64>; 8] {
    [l.s_l, o.s0, o.s1, Some(o.s2), o.s3, o.s4, o.s5, o.s_k()]
}

fn why(column: &str, o: &ObjectScore, report: &Report, l: &LayoutScore) -> String {
    let region = |r: &crate::score::RegionScores, test: &str| match o.region {
        Some(k) => format!(
            "{test} R{k}: {} of {} poses reached (GRASPA's script: {})",
            r.reached[k - 1],
            r.poses[k - 1],
            r.score_by_script(k)
                .map_or("-".to_owned(), |v| format!("{v:.2}"))
        ),
        None => "the object is not in a region of the layout".to_owned(),
    };
    match column {
        "S_L" => {
            let counted: Vec<&str> = l
                .objects
                .iter()
                .filter(|o| o.s_k().is_some())
                .map(|o| o.name.as_str())
                .collect();
            format!(
                "mean S_k of the counted objects ({}); by the other counting rule {}",
                counted.join(", "),
                l.s_l_other_rule
                    .map_or("N/A".to_owned(), |v| format!("{v:.2}"))
            )
        }
        "S0" => region(&report.s0, "reaching test"),
        "S1" => region(&report.s1, "camera-calibration test"),
        "S2" => "the file's <Graspable>".to_owned(),
        "S3" => format!(
            "mean of the file's quality_collision_free over {} trials",
            o.trials
        ),
        "S4" => format!("mean of the file's <Grasped> over {} trials", o.trials),
        "S5" => format!(
            "mean of the file's <GraspStability> over {} trials",
            o.trials
        ),
        _ => match &o.counted {
            Ok(()) => "eq. 4.19 per trial from the file, S4_t (S3_t + S5_t)".to_owned(),
            Err(e) => format!(
                "not counted: {e} (its trial score would be {})",
                o.trial_score
                    .map_or("N/A".to_owned(), |v| format!("{v:.2}"))
            ),
        },
    }
}

/// Compares a report with a published table, cell by cell. An object in only one of the two
/// gives one disagreement per column.
pub fn compare(report: &Report, reference: &[ReferenceRow]) -> Comparison {
    let mut out = Comparison {
        cells: 0,
        agreed: 0,
        disagreements: Vec::new(),
    };
    let mut check = |layout: u32,
                     object: &str,
                     column: &'static str,
                     published: Option<f64>,
                     data: Option<f64>,
                     why: String| {
        out.cells += 1;
        if agrees(published, data) {
            out.agreed += 1;
        } else {
            out.disagreements.push(Disagreement {
                layout,
                object: object.to_owned(),
                column,
                published,
                data,
                why,
            });
        }
    };
    for l in &report.layouts {
        let rows: Vec<&ReferenceRow> = reference.iter().filter(|r| r.layout == l.layout).collect();
        if rows.is_empty() {
            continue;
        }
        if let Some(o) = l.objects.first() {
            check(
                l.layout,
                "",
                "S_L",
                rows[0].values[0],
                l.s_l,
                why("S_L", o, report, l),
            );
        }
        for o in &l.objects {
            let row = rows.iter().find(|r| r.object == o.name);
            let data = cells(o, l);
            for (c, column) in COLUMNS.iter().enumerate().skip(1) {
                let published = row.and_then(|r| r.values[c]);
                let reason = if row.is_none() {
                    "the object has a grasp file but no row in the published table".to_owned()
                } else {
                    why(column, o, report, l)
                };
                check(l.layout, &o.name, column, published, data[c], reason);
            }
        }
        for r in rows
            .iter()
            .filter(|r| !l.objects.iter().any(|o| o.name == r.object))
        {
            for (c, column) in COLUMNS.iter().enumerate().skip(1) {
                check(
                    l.layout,
                    &r.object,
                    column,
                    r.values[c],
                    None,
                    "the published table has the object, the data has no grasp file for it"
                        .to_owned(),
                );
            }
        }
    }
    out
}
