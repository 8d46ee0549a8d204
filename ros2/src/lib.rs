//! ROS 2 messages without ROS.
//!
//! [`cdr`] is the OMG CDR encoding ROS 2 puts on the wire (little endian,
//! the 4-byte encapsulation header, alignment from the end of that header),
//! with a reader that checks every length against the bytes it has: a
//! hostile or truncated payload is a typed error, never a panic or a huge
//! allocation. [`msg`] holds the messages an exploring robot and RViz speak
//! (`sensor_msgs/LaserScan`, `tf2_msgs/TFMessage`, `nav_msgs/Odometry`,
//! `nav_msgs/OccupancyGrid`, `geometry_msgs/PoseStamped` and `Twist`,
//! `visualization_msgs/MarkerArray`), each encoded field for field as its
//! `.msg` definition lists them, per ROS 2 distribution where they differ.
//! [`rmw`] is rmw_zenoh's side of the wire: data keys, per-sample
//! attachments and the graph's liveliness tokens. [`node`] puts them
//! together over an aim transport session: a ROS 2 node without ROS.
//! [`convert`] turns scans and occupancy grids into the mapping crate's
//! types and back.

pub mod cdr;
pub mod convert;
pub mod msg;
pub mod node;
pub mod rmw;

pub use cdr::{decode, encode, CdrError, CdrReader, CdrWriter, Message};
pub use msg::Distro;
