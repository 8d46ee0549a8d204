//! ROS 2 robots in the fleet, over rmw_zenoh, without ROS.
//!
//! [`backend`] is a ROS 2 robot as the agent's `RobotBackend` (`aim agent`
//! with `[backend] kind = "ros2"`): its `LaserScan` and pose (the `/tf` chain
//! or `Odometry`) in, `cmd_vel` from the agent's path follower or a Nav2
//! goal out. [`config`] is that `[backend]` table, checked whole before
//! anything is declared; [`tf`] follows the robot's frame tree. [`sim_robot`] is
//! `aim ros2-sim`: simulated robots that speak the same topics, to try the
//! backend (and test it) without a robot. The messages and rmw_zenoh's wire
//! rules are `aim-ros2`'s.

pub mod backend;
pub mod config;
pub mod sim_robot;
pub mod tf;

pub use backend::Ros2Backend;
pub use config::{LaserMount, MapExtent, MapSource, Output, PoseSource, Ros2BackendConfig};
pub use sim_robot::{Ros2SimConfig, SimRobotReport};
