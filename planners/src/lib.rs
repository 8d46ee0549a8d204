//! Long-term goal selection.
//!
//! A [`Planner`] takes the planner's view of the fleet ([`PlannerView`]: joint map,
//! robots, frontier clusters, geodesic distances, histories, and in training the
//! privileged ground truth) and returns one goal per robot. The classical
//! planners of the paper's Table II live here; the learned AIM planner
//! implements the same trait in its own crate. Which frontiers are left
//! (given-up ones are not in the view) and what happens to a hold is the
//! episode's business (`aim_mapping::exploration::Supervisor`), not a
//! planner's.

mod assign;
pub mod coscan;
pub mod error;
pub mod hungarian;
pub mod mtsp;
pub mod nearest;
pub mod utility;
mod view;
pub mod voronoi;

pub use assign::assign_min_cost;
pub use error::PlannerError;
pub use view::{Decision, Goal, Planner, PlannerConfig, PlannerView, Privileged};

/// Names of the classical planners, as `aim eval --planners` spells them.
pub const CLASSICAL: [&str; 6] = [
    "nearest",
    "utility",
    "voronoi",
    "coscan",
    "mtsp",
    "hungarian",
];

/// Makes planners by name: [`Classical`] here, the learned planners'
/// registry in `aim-policy`. The evaluation harness and the planner service
/// take one of these, whichever planners it knows.
pub trait PlannerFactory: Sync {
    /// Every name [`create`](Self::create) accepts.
    fn names(&self) -> Vec<String>;

    /// A fresh planner called `name`.
    fn create(&self, name: &str, config: PlannerConfig) -> Result<Box<dyn Planner>, PlannerError>;
}

/// The classical planners ([`CLASSICAL`]) as a factory.
#[derive(Debug, Clone, Copy, Default)]
pub struct Classical;

impl PlannerFactory for Classical {
    fn names(&self) -> Vec<String> {
        CLASSICAL.iter().map(|&n| n.to_owned()).collect()
    }

    fn create(&self, name: &str, config: PlannerConfig) -> Result<Box<dyn Planner>, PlannerError> {
        classical(name, config)
    }
}

/// A classical planner by name.
pub fn classical(name: &str, config: PlannerConfig) -> Result<Box<dyn Planner>, PlannerError> {
    config.validate()?;
    Ok(match name {
        "nearest" => Box::new(nearest::Nearest::new(config)),
        "utility" => Box::new(utility::Utility::new(config)),
        "voronoi" => Box::new(voronoi::Voronoi::new(config)),
        "coscan" => Box::new(coscan::CoScan::new(config)),
        "mtsp" => Box::new(mtsp::Mtsp::new(config)),
        "hungarian" => Box::new(hungarian::Hungarian::new(config)),
        other => return Err(PlannerError::UnknownPlanner(other.to_owned())),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every classical planner is refused a sensor range that is not a
    /// positive number of metres, with the value in the error.
    #[test]
    fn a_sensor_range_that_is_not_positive_is_refused() {
        for range in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            for name in CLASSICAL {
                let cfg = PlannerConfig {
                    sensor_range_m: range,
                    ..PlannerConfig::default()
                };
                let Err(e) = classical(name, cfg) else {
                    panic!("{name} accepted sensor_range_m = {range}");
                };
                assert!(e.to_string().contains("sensor_range_m"), "{e}");
            }
        }
        for name in CLASSICAL {
            classical(name, PlannerConfig::default()).expect("the default");
        }
    }
}
