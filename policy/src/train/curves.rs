//! Training curves: `curves.csv` back into memory (for resume) and
//! `curves.png`.

use std::path::Path;

use aim_mapping::render::{LinePlot, Series};

use super::RoundReport;
use crate::PolicyError;

pub fn csv_row(r: &RoundReport) -> String {
    let mut row = format!(
        "{},{},{},{},{:.4},{:.1},{:.1},{:.4},{:.5},{:.5},{:.5},{:.5},{:.5},{:.2},{:.2}",
        r.phase,
        r.round,
        r.episodes,
        r.transitions,
        r.coverage,
        r.steps,
        r.t95,
        r.episode_return,
        r.policy_loss,
        r.value_loss,
        r.entropy,
        r.mi_loss,
        r.mi_estimate,
        r.secs,
        r.teacher_gain_steps
    );
    for l in &r.companion_losses {
        row.push_str(&format!(",{l:.5}"));
    }
    row
}

/// Rewrites `curves.csv` with `rows` (a resume drops rows after the last
/// checkpoint).
pub fn write_csv(path: &Path, header: &str, rows: &[RoundReport]) -> Result<(), PolicyError> {
    let mut text = format!("{header}\n");
    for r in rows {
        text.push_str(&csv_row(r));
        text.push('\n');
    }
    std::fs::write(path, text)?;
    Ok(())
}

/// Reads the rows of a previous run (for the picture after a resume).
pub fn read_csv(path: &Path) -> Option<Vec<RoundReport>> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut rows = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < 14 {
            continue;
        }
        let num = |i: usize| f[i].parse::<f64>().unwrap_or(f64::NAN);
        rows.push(RoundReport {
            phase: match f[0] {
                "ppo" => "ppo",
                "dagger" => "dagger",
                _ => "bc",
            },
            round: num(1) as usize,
            rounds: 0,
            episodes: num(2) as usize,
            transitions: num(3) as usize,
            coverage: num(4),
            steps: num(5),
            t95: num(6),
            episode_return: num(7),
            policy_loss: num(8),
            value_loss: num(9),
            entropy: num(10),
            mi_loss: num(11),
            mi_estimate: num(12),
            secs: num(13),
            // Files written before DAgger existed have no such column.
            teacher_gain_steps: f.get(14).and_then(|v| v.parse().ok()).unwrap_or(f64::NAN),
            companion_losses: f
                .iter()
                .skip(15)
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect(),
        });
    }
    Some(rows)
}

/// x: round (behaviour cloning, DAgger, then PPO); y in [0, 1]: mean episode
/// steps / max_steps (blue), mean coverage (green), mean episode return / its
/// maximum (red, PPO), policy entropy / its maximum (grey), policy loss / its
/// maximum (orange), the teacher's gain per label / its maximum (purple,
/// DAgger).
pub fn write_png(path: &Path, rows: &[RoundReport], max_steps: u64) -> Result<(), PolicyError> {
    let xs = rows.len().max(1) as f64;
    let series = |label: &str, f: &dyn Fn(&RoundReport) -> f64, scale: f64, colour| Series {
        label: label.to_owned(),
        points: rows
            .iter()
            .enumerate()
            .filter(|(_, r)| f(r).is_finite())
            .map(|(i, r)| (i as f64, f(r) / scale))
            .collect(),
        colour,
    };
    let max_of = |f: &dyn Fn(&RoundReport) -> f64| {
        rows.iter()
            .map(f)
            .filter(|v| v.is_finite())
            .fold(1e-9f64, |a, v| a.max(v.abs()))
    };
    let plots = [
        series(
            "episode steps / step limit",
            &|r| r.steps,
            max_steps as f64,
            [30, 90, 200],
        ),
        series("coverage", &|r| r.coverage, 1.0, [30, 160, 60]),
        series(
            "return / its max (PPO)",
            &|r| r.episode_return,
            max_of(&|r| r.episode_return),
            [200, 40, 40],
        ),
        series(
            "entropy / its max",
            &|r| r.entropy,
            max_of(&|r| r.entropy),
            [140, 140, 140],
        ),
        series(
            "policy loss / its max",
            &|r| r.policy_loss,
            max_of(&|r| r.policy_loss),
            [230, 140, 20],
        ),
        series(
            "teacher gain per label / its max (DAgger)",
            &|r| r.teacher_gain_steps,
            max_of(&|r| r.teacher_gain_steps),
            [150, 60, 200],
        ),
    ];
    let plot = LinePlot {
        title: "Training curves (each scaled to 0-1)",
        x_label: "round (cloning, DAgger, then PPO)",
        y_label: "scaled value",
        series: &plots,
        x_max: xs,
        y_max: 1.0,
    };
    plot.canvas(640, 360).save_png(path)?;
    std::fs::write(path.with_extension("svg"), plot.svg())?;
    Ok(())
}
