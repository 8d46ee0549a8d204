//! Paired comparisons for `report.md` and `comparisons.json`: every planner
//! that is not classical against the best classical planner of each size class
//! and robot count (lowest mean T95 there), on the same episodes (map, robot
//! count and seed), with percentile-bootstrap 95 % confidence intervals of the
//! mean T95 difference. An episode that never reached 95 % counts T95 as the
//! step limit, as in the tables.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::EpisodeRecord;
use aim_stats::{median, percentile_of_sorted};

/// Bootstrap resamples per interval.
pub const RESAMPLES: usize = 10_000;

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    pub planner: String,
    /// The best classical planner of the group.
    pub against: String,
    /// `small`, `medium`, `large`, or `N robots`.
    pub group: String,
    /// Paired episodes.
    pub episodes: usize,
    pub t95_mean: f64,
    pub against_t95_mean: f64,
    pub t95_median: f64,
    pub against_t95_median: f64,
    pub missed: usize,
    pub against_missed: usize,
    /// Mean of the paired differences (planner minus best classical), steps.
    pub diff_mean_steps: f64,
    pub diff_ci_steps: (f64, f64),
    /// `mean(planner) / mean(best) - 1` and its interval.
    pub relative: f64,
    pub relative_ci: (f64, f64),
}

/// SplitMix64: a small seeded generator, so intervals are reproducible.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

fn t95(r: &EpisodeRecord, max_steps: u64) -> f64 {
    r.t95.unwrap_or(max_steps) as f64
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Compares `a` with `b` on their common episodes (pairs `(a_t95, b_t95)`).
fn paired(pairs: &[(f64, f64)], seed: u64) -> (f64, (f64, f64), f64, (f64, f64)) {
    let a: Vec<f64> = pairs.iter().map(|p| p.0).collect();
    let b: Vec<f64> = pairs.iter().map(|p| p.1).collect();
    let diff = mean(&a) - mean(&b);
    let rel = mean(&a) / mean(&b) - 1.0;
    let mut rng = SplitMix(seed);
    let n = pairs.len();
    let (mut diffs, mut rels) = (Vec::with_capacity(RESAMPLES), Vec::with_capacity(RESAMPLES));
    for _ in 0..RESAMPLES {
        let (mut sa, mut sb) = (0.0, 0.0);
        for _ in 0..n {
            let (x, y) = pairs[rng.below(n)];
            sa += x;
            sb += y;
        }
        diffs.push((sa - sb) / n as f64);
        rels.push(sa / sb - 1.0);
    }
    diffs.sort_by(f64::total_cmp);
    rels.sort_by(f64::total_cmp);
    let at = |v: &[f64], p| percentile_of_sorted(v, p).unwrap_or(f64::NAN);
    let ci = |v: &[f64]| (at(v, 0.025), at(v, 0.975));
    (diff, ci(&diffs), rel, ci(&rels))
}

/// An episode's identity: map, size class, robot count, seed.
type Key = (String, String, usize, u64);
type KeyFilter = dyn Fn(&Key) -> bool;

/// Every non-classical planner against the best classical planner of every
/// size class and every robot count.
pub fn against_best_classical(
    records: &[EpisodeRecord],
    classical: &[&str],
    max_steps: u64,
) -> Vec<Comparison> {
    let mut by_planner: BTreeMap<&str, BTreeMap<Key, &EpisodeRecord>> = BTreeMap::new();
    let mut order: Vec<&str> = Vec::new();
    for r in records {
        if !order.contains(&r.planner.as_str()) {
            order.push(&r.planner);
        }
        by_planner
            .entry(&r.planner)
            .or_default()
            .insert((r.map.clone(), r.size_class.clone(), r.robots, r.seed), r);
    }
    let mut groups: Vec<(String, Box<KeyFilter>)> = Vec::new();
    for class in ["small", "medium", "large"] {
        if records.iter().any(|r| r.size_class == class) {
            groups.push((class.to_owned(), Box::new(move |k: &Key| k.1 == class)));
        }
    }
    let mut robot_counts: Vec<usize> = records.iter().map(|r| r.robots).collect();
    robot_counts.sort_unstable();
    robot_counts.dedup();
    for n in robot_counts {
        groups.push((format!("{n} robots"), Box::new(move |k: &Key| k.2 == n)));
    }
    let mut out = Vec::new();
    for (gi, (group, keep)) in groups.iter().enumerate() {
        let group_mean = |p: &str| {
            let v: Vec<f64> = by_planner[p]
                .iter()
                .filter(|(k, _)| keep(k))
                .map(|(_, r)| t95(r, max_steps))
                .collect();
            (!v.is_empty()).then(|| mean(&v))
        };
        let Some(best) = order
            .iter()
            .filter(|p| classical.contains(p))
            .filter_map(|p| group_mean(p).map(|m| (*p, m)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(p, _)| p)
        else {
            continue;
        };
        for (pi, p) in order.iter().enumerate() {
            if classical.contains(p) {
                continue;
            }
            let mut pairs = Vec::new();
            let (mut missed, mut against_missed) = (0, 0);
            for (k, r) in by_planner[p].iter().filter(|(k, _)| keep(k)) {
                if let Some(b) = by_planner[best].get(k) {
                    pairs.push((t95(r, max_steps), t95(b, max_steps)));
                    missed += usize::from(r.t95.is_none());
                    against_missed += usize::from(b.t95.is_none());
                }
            }
            if pairs.is_empty() {
                continue;
            }
            let seed = 0xC0FF_EE00 ^ ((gi as u64) << 20) ^ pi as u64;
            let (diff, diff_ci, rel, rel_ci) = paired(&pairs, seed);
            let a: Vec<f64> = pairs.iter().map(|p| p.0).collect();
            let b: Vec<f64> = pairs.iter().map(|p| p.1).collect();
            out.push(Comparison {
                planner: (*p).to_owned(),
                against: best.to_owned(),
                group: group.clone(),
                episodes: pairs.len(),
                t95_mean: mean(&a),
                against_t95_mean: mean(&b),
                t95_median: median(&a),
                against_t95_median: median(&b),
                missed,
                against_missed,
                diff_mean_steps: diff,
                diff_ci_steps: diff_ci,
                relative: rel,
                relative_ci: rel_ci,
            });
        }
    }
    out
}

/// The `report.md` section.
pub fn markdown(comparisons: &[Comparison]) -> String {
    use std::fmt::Write as _;
    if comparisons.is_empty() {
        return String::new();
    }
    let mut out = format!(
        "\n## Paired against the best classical planner\n\nEach planner that is not classical against the classical planner with the lowest mean T95 in the group, on the same episodes (map, robot count, seed). Δ: mean of the paired T95 differences, steps; relative: mean T95 / the best's - 1; brackets: percentile-bootstrap 95 % intervals ({RESAMPLES} resamples of the pairs). Negative is faster.\n\n| planner | group | best classical | episodes | mean T95 | median T95 | missed T95 | Δ steps [95 % CI] | relative [95 % CI] |\n|---|---|---|---:|---|---|---|---|---|\n"
    );
    for c in comparisons {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {:.0} vs {:.0} | {:.0} vs {:.0} | {} vs {} | {:+.1} [{:+.1}, {:+.1}] | {:+.1} % [{:+.1}, {:+.1}] |",
            c.planner,
            c.group,
            c.against,
            c.episodes,
            c.t95_mean,
            c.against_t95_mean,
            c.t95_median,
            c.against_t95_median,
            c.missed,
            c.against_missed,
            c.diff_mean_steps,
            c.diff_ci_steps.0,
            c.diff_ci_steps.1,
            100.0 * c.relative,
            100.0 * c.relative_ci.0,
            100.0 * c.relative_ci.1,
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record(
        planner: &str,
        map: &str,
        class: &str,
        robots: usize,
        t95: Option<u64>,
    ) -> EpisodeRecord {
        EpisodeRecord {
            planner: planner.into(),
            map: map.into(),
            size_class: class.into(),
            robots,
            seed: 0,
            steps: 0,
            coverage: 1.0,
            t90: None,
            t95,
            total_distance_m: 0.0,
            overlap_ratio: 0.0,
            decision_ms_p50: 0.0,
            decision_ms_p99: 0.0,
            complete: true,
            reachable_coverage: 1.0,
            goal_overrides: 0,
            given_up_cells: 0,
            decision_ms: Vec::new(),
            coverage_curve: Vec::new(),
        }
    }

    #[test]
    fn pairs_with_the_best_classical_planner_and_brackets_the_difference() {
        let mut rs = Vec::new();
        for i in 0..40u64 {
            let map = format!("m{i}");
            rs.push(record("slow", &map, "small", 3, Some(200 + i)));
            rs.push(record("fast", &map, "small", 3, Some(100 + i)));
            // Learned: 10 % faster than "fast" on every episode, plus noise.
            let noise = (i % 5) as f64 - 2.0;
            rs.push(record(
                "learned",
                &map,
                "small",
                3,
                Some((0.9 * (100 + i) as f64 + noise) as u64),
            ));
        }
        // One episode the learned planner never finished.
        rs.push(record("fast", "extra", "small", 3, Some(120)));
        rs.push(record("learned", "extra", "small", 3, None));
        let c = against_best_classical(&rs, &["slow", "fast"], 1000);
        assert_eq!(c.len(), 2, "one size class and one robot count");
        let small = &c[0];
        assert_eq!(
            (small.planner.as_str(), small.against.as_str()),
            ("learned", "fast")
        );
        assert_eq!(small.group, "small");
        assert_eq!(small.episodes, 41);
        assert_eq!((small.missed, small.against_missed), (1, 0));
        assert!(small.diff_ci_steps.0 <= small.diff_mean_steps);
        assert!(small.diff_mean_steps <= small.diff_ci_steps.1);
        assert!(small.relative_ci.0 <= small.relative && small.relative <= small.relative_ci.1);
        // The unfinished episode counts 1000 steps: the mean is no longer faster,
        // and the interval says the difference is uncertain.
        assert!(small.diff_ci_steps.1 > 0.0);
        let without: Vec<EpisodeRecord> = rs.into_iter().filter(|r| r.map != "extra").collect();
        let c = against_best_classical(&without, &["slow", "fast"], 1000);
        assert!(c[0].relative_ci.1 < -0.05, "{:?}", c[0]);
        assert!(markdown(&c).contains("| learned | small | fast | 40 |"));
    }
}
