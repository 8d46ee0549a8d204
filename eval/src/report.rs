//! The outputs of `aim eval`: `episodes.csv`, `summary.json`, `report.md` and
//! PNG plots.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use aim_mapping::render::{robot_colour, Canvas, LinePlot, Series};
use serde::Serialize;

use crate::{EpisodeRecord, EvalError};

/// One aggregated row of `summary.json`: a planner on one size class with one
/// robot count. An episode that never reached 95 % counts T95 as the step limit;
/// `t95_missing` says how many did.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SummaryRow {
    pub planner: String,
    pub size_class: String,
    pub robots: usize,
    pub episodes: usize,
    pub steps_mean: f64,
    pub steps_std: f64,
    pub coverage_mean: f64,
    pub t90_mean: f64,
    pub t95_mean: f64,
    pub t95_missing: usize,
    pub distance_mean: f64,
    pub overlap_mean: f64,
    pub complete: usize,
    /// Episodes declared complete too early ([`EpisodeRecord::premature`]).
    pub premature: usize,
    /// Episodes at the step limit below 95 % coverage ([`EpisodeRecord::stalled`]).
    pub stalled: usize,
    pub decision_ms_p99: f64,
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        0.0
    } else {
        s / n as f64
    }
}

pub fn summarize(records: &[EpisodeRecord], max_steps: u64) -> Vec<SummaryRow> {
    let mut groups: BTreeMap<(String, usize, usize), Vec<&EpisodeRecord>> = BTreeMap::new();
    let class_rank = |c: &str| match c {
        "small" => 0,
        "medium" => 1,
        _ => 2,
    };
    for r in records {
        groups
            .entry((r.planner.clone(), class_rank(&r.size_class), r.robots))
            .or_default()
            .push(r);
    }
    groups
        .into_values()
        .map(|g| {
            let steps_mean = mean(g.iter().map(|r| r.steps as f64));
            let var = mean(g.iter().map(|r| (r.steps as f64 - steps_mean).powi(2)));
            let [latency_p99] = aim_stats::percentiles(
                g.iter().flat_map(|r| r.decision_ms.iter().copied()),
                [0.99],
            );
            SummaryRow {
                planner: g[0].planner.clone(),
                size_class: g[0].size_class.clone(),
                robots: g[0].robots,
                episodes: g.len(),
                steps_mean,
                steps_std: var.sqrt(),
                coverage_mean: mean(g.iter().map(|r| r.coverage)),
                t90_mean: mean(g.iter().map(|r| r.t90.unwrap_or(max_steps) as f64)),
                t95_mean: mean(g.iter().map(|r| r.t95.unwrap_or(max_steps) as f64)),
                t95_missing: g.iter().filter(|r| r.t95.is_none()).count(),
                distance_mean: mean(g.iter().map(|r| r.total_distance_m)),
                overlap_mean: mean(g.iter().map(|r| r.overlap_ratio)),
                complete: g.iter().filter(|r| r.complete).count(),
                premature: g.iter().filter(|r| r.premature()).count(),
                stalled: g.iter().filter(|r| r.stalled()).count(),
                decision_ms_p99: latency_p99,
            }
        })
        .collect()
}

fn write(path: &Path, data: &[u8]) -> Result<(), EvalError> {
    std::fs::write(path, data).map_err(|e| EvalError::Write {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

pub const CSV_HEADER: &str = "planner,map,size_class,robots,seed,steps,coverage,t90,t95,total_distance_m,overlap_ratio,complete,reachable_coverage,goal_overrides,given_up_cells,decision_ms_p50,decision_ms_p99";

/// `episodes.csv`: one row per episode. Everything but the two latency columns
/// (wall clock) is a function of the seeds.
pub fn episodes_csv(records: &[EpisodeRecord]) -> String {
    // Map names come from file names: the csv writer quotes what needs it.
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut rows: Vec<Vec<String>> = vec![CSV_HEADER.split(',').map(str::to_owned).collect()];
    let opt = |v: Option<u64>| v.map_or(String::new(), |v| v.to_string());
    for r in records {
        rows.push(vec![
            r.planner.clone(),
            r.map.clone(),
            r.size_class.to_string(),
            r.robots.to_string(),
            r.seed.to_string(),
            r.steps.to_string(),
            format!("{:.6}", r.coverage),
            opt(r.t90),
            opt(r.t95),
            format!("{:.3}", r.total_distance_m),
            format!("{:.6}", r.overlap_ratio),
            r.complete.to_string(),
            format!("{:.6}", r.reachable_coverage),
            r.goal_overrides.to_string(),
            r.given_up_cells.to_string(),
            format!("{:.3}", r.decision_ms_p50),
            format!("{:.3}", r.decision_ms_p99),
        ]);
    }
    for row in rows {
        // Writing into a Vec cannot fail.
        let _ = w.write_record(&row);
    }
    w.into_inner()
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .unwrap_or_default()
}

/// `skipped.csv`: maps (and robot counts) an evaluation could not use, and why.
pub fn skipped_csv(skipped: &[crate::Skipped]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let _ = w.write_record(["map", "robots", "reason"]);
    for s in skipped {
        let robots = s.robots.map_or(String::new(), |n| n.to_string());
        let _ = w.write_record([s.map.as_str(), robots.as_str(), s.reason.as_str()]);
    }
    w.into_inner()
        .map(|b| String::from_utf8_lossy(&b).into_owned())
        .unwrap_or_default()
}

/// `report.md`: the paper's layout, by size class and by robot count.
pub fn report_markdown(
    rows: &[SummaryRow],
    planners: &[String],
    command: &str,
    max_steps: u64,
) -> String {
    let mut out = format!(
        "# Evaluation report\n\nCommand: `{command}`\n\nCells: mean steps (T95; an episode that never reached 95 % coverage counts {max_steps}) / mean final coverage. Lower steps are better.\n\n"
    );
    let cell = |f: &dyn Fn(&SummaryRow) -> bool, p: &str| {
        let sel: Vec<&SummaryRow> = rows.iter().filter(|r| r.planner == p && f(r)).collect();
        if sel.is_empty() {
            return "–".to_owned();
        }
        let n: usize = sel.iter().map(|r| r.episodes).sum();
        let w = |g: &dyn Fn(&SummaryRow) -> f64| {
            sel.iter().map(|r| g(r) * r.episodes as f64).sum::<f64>() / n as f64
        };
        format!(
            "{:.0} / {:.1} %",
            w(&|r| r.t95_mean),
            100.0 * w(&|r| r.coverage_mean)
        )
    };
    let classes: Vec<String> = ["small", "medium", "large"]
        .into_iter()
        .filter(|c| rows.iter().any(|r| r.size_class == *c))
        .map(String::from)
        .collect();
    let mut robots: Vec<usize> = rows.iter().map(|r| r.robots).collect();
    robots.sort_unstable();
    robots.dedup();
    out.push_str("## By scene size\n\n| planner |");
    for c in &classes {
        let _ = write!(out, " {c} |");
    }
    out.push_str("\n|---|");
    out.push_str(&"---:|".repeat(classes.len()));
    out.push('\n');
    for p in planners {
        let _ = write!(out, "| {p} |");
        for c in &classes {
            let _ = write!(out, " {} |", cell(&|r: &SummaryRow| &r.size_class == c, p));
        }
        out.push('\n');
    }
    out.push_str("\n## By robot count\n\n| planner |");
    for n in &robots {
        let _ = write!(out, " {n} robots |");
    }
    out.push_str("\n|---|");
    out.push_str(&"---:|".repeat(robots.len()));
    out.push('\n');
    for p in planners {
        let _ = write!(out, "| {p} |");
        for n in &robots {
            let _ = write!(out, " {} |", cell(&|r: &SummaryRow| r.robots == *n, p));
        }
        out.push('\n');
    }
    out.push_str("\n## Completion\n\nCells: episodes declared complete below 99 % of the reachable area / episodes at the step limit below 95 % coverage, of all episodes.\n\n| planner |");
    for c in &classes {
        let _ = write!(out, " {c} |");
    }
    out.push_str("\n|---|");
    out.push_str(&"---:|".repeat(classes.len()));
    out.push('\n');
    for p in planners {
        let _ = write!(out, "| {p} |");
        for c in &classes {
            let sel = rows
                .iter()
                .filter(|r| &r.planner == p && &r.size_class == c);
            let (mut pre, mut st, mut n) = (0, 0, 0);
            for r in sel {
                pre += r.premature;
                st += r.stalled;
                n += r.episodes;
            }
            let _ = write!(out, " {pre} / {st} of {n} |");
        }
        out.push('\n');
    }
    out.push_str("\n## Plots\n\n`coverage.png` and `coverage.svg` (the same plot, each with its title, axes, ticks and legend): mean coverage (y, 0 to 1) against steps (x, 0 to the longest episode's steps rounded up to 50), one line per planner in these colours: ");
    for (k, p) in planners.iter().enumerate() {
        let [r, g, b] = robot_colour(k);
        let _ = write!(out, "{p} = rgb({r},{g},{b}); ");
    }
    out.push_str("\n\n`trajectory-<planner>.png`: the first episode each planner simulated in this run (the set's first, unless a resumed run found it in its journal) at its end (grey unknown, white free, black occupied, blue frontiers, one colour per robot).\n");
    out
}

/// Writes `coverage.png` and `coverage.svg` to `out`: the mean coverage
/// curve per planner (episodes padded with their last value), over
/// [`plot_steps`].
fn write_coverage_plot(
    records: &[EpisodeRecord],
    planners: &[String],
    max_steps: u64,
    out: &Path,
) -> Result<(), EvalError> {
    let steps = plot_steps_of(records, max_steps);
    let series = coverage_series(records, planners, steps);
    let plot = LinePlot {
        title: "Mean coverage of the explorable free space",
        x_label: "simulation steps",
        y_label: "coverage (0-1)",
        series: &series,
        x_max: steps as f64,
        y_max: 1.0,
    };
    plot.canvas(800, 420).save_png(&out.join("coverage.png"))?;
    write(&out.join("coverage.svg"), plot.svg().as_bytes())
}

fn plot_steps_of(records: &[EpisodeRecord], max_steps: u64) -> u64 {
    plot_steps(records.iter().map(|r| r.steps), max_steps)
}

/// The steps a coverage plot spans: the longest episode, rounded up to a
/// multiple of 50 and at most the step limit (episodes end far before a
/// 3,000-step limit, and a plot that wide shows nothing of them).
pub fn plot_steps(episode_steps: impl IntoIterator<Item = u64>, max_steps: u64) -> u64 {
    let longest = episode_steps.into_iter().max().unwrap_or(max_steps);
    longest
        .div_ceil(50)
        .saturating_mul(50)
        .clamp(1, max_steps.max(1))
}

/// Mean coverage against steps, one series per planner (named by it).
fn coverage_series(records: &[EpisodeRecord], planners: &[String], max_steps: u64) -> Vec<Series> {
    planners
        .iter()
        .enumerate()
        .map(|(k, p)| {
            let eps: Vec<&EpisodeRecord> = records.iter().filter(|r| &r.planner == p).collect();
            let stride = (max_steps / 300).max(1);
            // Every stride-th step, and the last one, so the curve reaches
            // the axis' end.
            let steps = (0..=max_steps)
                .step_by(stride as usize)
                .chain((!max_steps.is_multiple_of(stride)).then_some(max_steps));
            let points = steps
                .map(|s| {
                    let m = mean(eps.iter().map(|r| {
                        if s == 0 {
                            0.0
                        } else {
                            let i = (s as usize - 1).min(r.coverage_curve.len().saturating_sub(1));
                            r.coverage_curve.get(i).copied().unwrap_or(r.coverage)
                        }
                    }));
                    (s as f64, m)
                })
                .collect();
            Series {
                label: p.clone(),
                points,
                colour: robot_colour(k),
            }
        })
        .collect()
}

/// What made an evaluation's outputs (recorded in `summary.json`).
#[derive(Debug, Clone, Serialize)]
pub struct Provenance {
    pub command: String,
    pub version: String,
    /// `git describe --always --dirty` where it ran.
    pub commit: String,
    pub seed: u64,
    pub max_steps: u64,
}

/// `summary.json`: the provenance and the summary rows.
#[derive(Debug, Serialize)]
struct SummaryFile<'a> {
    #[serde(flatten)]
    provenance: &'a Provenance,
    rows: &'a [SummaryRow],
}

/// Writes all outputs into `out`.
pub fn write_all(
    out: &Path,
    records: &[EpisodeRecord],
    pictures: &[(String, Canvas)],
    planners: &[String],
    provenance: &Provenance,
) -> Result<Vec<SummaryRow>, EvalError> {
    let (command, max_steps) = (provenance.command.as_str(), provenance.max_steps);
    std::fs::create_dir_all(out).map_err(|e| EvalError::Write {
        path: out.display().to_string(),
        reason: e.to_string(),
    })?;
    write(&out.join("episodes.csv"), episodes_csv(records).as_bytes())?;
    let rows = summarize(records, max_steps);
    let summary = SummaryFile {
        provenance,
        rows: &rows,
    };
    let json = serde_json::to_string_pretty(&summary).map_err(|e| EvalError::Write {
        path: "summary.json".into(),
        reason: e.to_string(),
    })?;
    write(&out.join("summary.json"), json.as_bytes())?;
    let comparisons =
        crate::compare::against_best_classical(records, &aim_planners::CLASSICAL, max_steps);
    let json = serde_json::to_string_pretty(&comparisons).map_err(|e| EvalError::Write {
        path: "comparisons.json".into(),
        reason: e.to_string(),
    })?;
    write(&out.join("comparisons.json"), json.as_bytes())?;
    let mut md = report_markdown(&rows, planners, command, max_steps);
    md.push_str(&crate::compare::markdown(&comparisons));
    write(&out.join("report.md"), md.as_bytes())?;
    write_coverage_plot(records, planners, max_steps, out)?;
    for (planner, canvas) in pictures {
        canvas.save_png(&out.join(format!("trajectory-{planner}.png")))?;
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::{plot_steps, skipped_csv};
    use crate::Skipped;

    #[test]
    fn a_coverage_plot_spans_the_longest_episode_not_the_step_limit() {
        assert_eq!(plot_steps([119, 183], 3000), 200);
        assert_eq!(plot_steps([200], 3000), 200);
        assert_eq!(plot_steps([2990], 3000), 3000);
        assert_eq!(plot_steps(std::iter::empty(), 3000), 3000);
        assert_eq!(plot_steps([0], 3000), 1);
    }

    #[test]
    fn map_names_with_commas_and_quotes_survive_the_csv() {
        let skipped = vec![Skipped {
            map: "floor 2, \"east\" wing.yaml".into(),
            robots: Some(4),
            reason: "no free start cell".into(),
        }];
        let text = skipped_csv(&skipped);
        let mut r = csv::Reader::from_reader(text.as_bytes());
        let rows: Vec<csv::StringRecord> = r.records().map(|x| x.expect("row")).collect();
        assert_eq!(rows.len(), 1);
        assert_eq!(&rows[0][0], "floor 2, \"east\" wing.yaml");
        assert_eq!(&rows[0][1], "4");
        assert_eq!(&rows[0][2], "no free start cell");
    }
}
