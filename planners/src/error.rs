#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    #[error("unknown planner {0:?} (expected one of nearest, utility, voronoi, coscan, mtsp, hungarian, aim, ncm)")]
    UnknownPlanner(String),
    #[error("planner {planner}: {reason}")]
    Failed {
        planner: &'static str,
        reason: String,
    },
}
