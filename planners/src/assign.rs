//! Optimal assignment of robots to targets (Hungarian / Kuhn-Munkres, from the
//! `pathfinding` crate).

use pathfinding::kuhn_munkres::kuhn_munkres_min;
use pathfinding::matrix::Matrix;

/// Costs are scaled to integer millimetres for the solver.
const SCALE: f64 = 1000.0;
/// Cost of an impossible pairing (a solver needs finite numbers).
const IMPOSSIBLE: i64 = 1 << 50;
/// Extra cost of the k-th copy of a target when there are fewer targets than
/// robots, so targets are shared only when they must be.
const SHARE_PENALTY: i64 = 1 << 36;

/// Minimum-total-cost assignment of rows (robots) to columns (targets),
/// `costs[row][col]` in metres, infinite when impossible. With fewer targets than
/// robots, targets are shared (each robot still gets one). Returns the column per
/// row, `None` where every option was impossible. Deterministic: ties go to the
/// lower index.
pub fn assign_min_cost(costs: &[Vec<f64>]) -> Vec<Option<usize>> {
    let rows = costs.len();
    let cols = costs.first().map_or(0, Vec::len);
    if rows == 0 || cols == 0 {
        return vec![None; rows];
    }
    let copies = rows.div_ceil(cols);
    let width = cols * copies;
    let mut data = Vec::with_capacity(rows * width);
    for row in costs {
        for k in 0..copies {
            for &c in row.iter().take(cols) {
                data.push(if c.is_finite() {
                    (c * SCALE).round() as i64 + k as i64 * SHARE_PENALTY
                } else {
                    IMPOSSIBLE
                });
            }
        }
    }
    let Ok(matrix) = Matrix::from_vec(rows, width, data) else {
        return vec![None; rows];
    };
    let (_, assignment) = kuhn_munkres_min(&matrix);
    assignment
        .into_iter()
        .enumerate()
        .map(|(r, col)| {
            let target = col % cols;
            costs[r][target].is_finite().then_some(target)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn assigns_optimally_and_shares_when_short() {
        let inf = f64::INFINITY;
        // Greedy would give robot 0 target 0 (cost 1) and robot 1 target 1 (cost 10).
        let costs = vec![vec![1.0, 2.0], vec![1.5, 10.0]];
        assert_eq!(assign_min_cost(&costs), vec![Some(1), Some(0)]);
        // Three robots, one target: all share it.
        let one = vec![vec![3.0], vec![1.0], vec![2.0]];
        assert_eq!(assign_min_cost(&one), vec![Some(0); 3]);
        // Unreachable everywhere gives None.
        assert_eq!(assign_min_cost(&[vec![inf, inf]]), vec![None]);
        assert_eq!(assign_min_cost(&[vec![], vec![]]), vec![None, None]);
    }
}
