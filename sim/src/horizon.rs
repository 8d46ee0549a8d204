//! When a planning horizon ends: a robot arrives at its goal, or one makes no
//! progress for `stuck_steps`. Shared by the in-process environment and the
//! lockstep sim-bridge, so both end horizons on exactly the same steps.

#[derive(Debug, Clone)]
pub struct HorizonTracker {
    tolerance_cells: f32,
    stuck_steps: u32,
    start: Vec<f32>,
    best: Vec<f32>,
    since_progress: Vec<u32>,
}

impl HorizonTracker {
    /// `start_distance[r]`: robot r's geodesic distance to its goal at the
    /// start of the horizon, cells (infinite without a path).
    pub fn new(start_distance: Vec<f32>, tolerance_cells: f32, stuck_steps: u32) -> Self {
        let n = start_distance.len();
        Self {
            tolerance_cells,
            stuck_steps,
            start: start_distance,
            best: vec![f32::INFINITY; n],
            since_progress: vec![0; n],
        }
    }

    pub fn tolerance_cells(&self) -> f32 {
        self.tolerance_cells
    }

    /// Robot `r` moved and is now `d` cells from its goal. True when this
    /// ends the horizon: it arrived (a robot that started at its goal, i.e.
    /// holds or was sent back to the same frontier, does not end it), or it
    /// has made no progress for `stuck_steps`.
    pub fn update(&mut self, r: usize, d: f32) -> bool {
        let started_away = self.start[r] > self.tolerance_cells;
        let mut end = d <= self.tolerance_cells && started_away;
        if d < self.best[r] - 0.5 {
            self.best[r] = d;
            self.since_progress[r] = 0;
        } else if started_away {
            self.since_progress[r] += 1;
            if self.since_progress[r] >= self.stuck_steps {
                end = true;
            }
        }
        end
    }
}
