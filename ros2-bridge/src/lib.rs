//! ROS 2 robots in the fleet, over rmw_zenoh, without ROS.
//!
//! [`backend`] is a ROS 2 robot as the agent's `RobotBackend` (`aim agent`
//! with `[backend] kind = "ros2"`): its `LaserScan` and pose (the `/tf` chain
//! or `Odometry`) in, `cmd_vel` from the agent's path follower or a Nav2
//! goal out. [`config`] is that `[backend]` table, checked whole before
//! anything is declared; [`tf`] follows the robot's frame tree. The
//! messages and rmw_zenoh's wire rules are `aim-ros2`'s; simulated ROS 2
//! robots to try the backend with are `aim sim`'s (`[sim] interface =
//! "ros2"`).

pub mod backend;
pub mod config;
pub mod tf;

pub use backend::Ros2Backend;
pub use config::{LaserMount, MapExtent, MapSource, Output, PoseSource, Ros2BackendConfig};
