//! Received bytes to domain types. Every check the contract states is made here,
//! once, so services only ever see valid values.

use aim_mapping::{CellRegion, GridGeometry, MapPatch, Pose2, WorldPoint};
use prost::Message;

use crate::cells::decode_cells;
use crate::pb;
use crate::{RobotId, WireError};

/// Receiver-side limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WireLimits {
    /// Largest accepted grid side, cells.
    pub max_grid_side_cells: u32,
    /// Largest accepted grid, cells.
    pub max_grid_cells: u64,
    /// Largest accepted number of goals in one assignment.
    pub max_goals: usize,
}

impl Default for WireLimits {
    fn default() -> Self {
        Self {
            max_grid_side_cells: 4096,
            max_grid_cells: 4096 * 4096,
            max_goals: 4096,
        }
    }
}

/// A validated pose message.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseSample {
    pub robot: RobotId,
    pub seq: u64,
    pub stamp_ns: u64,
    pub pose: Pose2,
}

/// A validated map update (agent map or joint map).
#[derive(Debug, Clone, PartialEq)]
pub struct MapDelta {
    /// The sender; `None` for the planner's joint map.
    pub robot: Option<RobotId>,
    pub seq: u64,
    pub stamp_ns: u64,
    pub geometry: GridGeometry,
    pub patch: MapPatch,
    pub full_frame: bool,
}

/// One validated goal.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotGoal {
    pub robot: RobotId,
    pub target: WorldPoint,
    pub cluster_id: Option<u32>,
}

/// A validated goal assignment.
#[derive(Debug, Clone, PartialEq)]
pub struct GoalSet {
    pub decision_id: u64,
    pub stamp_ns: u64,
    pub planner: String,
    pub goals: Vec<RobotGoal>,
    pub complete: bool,
    /// Lockstep: the barrier answered (0 in real-time mode).
    pub boundary: u64,
    /// Lockstep: the joint-map update this decision was made on.
    pub joint_map_seq: u64,
    /// Robots told to hold where they are.
    pub hold: Vec<RobotId>,
}

/// A validated `LockstepBarrier`.
#[derive(Debug, Clone, PartialEq)]
pub struct Barrier {
    pub boundary: u64,
    pub step: u64,
    /// `(robot, pose_seq, map_seq)` in the order the planner must use.
    pub robots: Vec<(RobotId, u64, u64)>,
}

fn finite(field: &'static str, v: f64) -> Result<f64, WireError> {
    if v.is_finite() {
        Ok(v)
    } else {
        Err(WireError::NonFinite(field))
    }
}

pub fn pose(bytes: &[u8]) -> Result<PoseSample, WireError> {
    let msg = pb::RobotPose::decode(bytes)?;
    let p = msg.pose.ok_or(WireError::MissingField("pose"))?;
    Ok(PoseSample {
        robot: RobotId::new(msg.robot_id)?,
        seq: msg.seq,
        stamp_ns: msg.stamp_ns,
        pose: Pose2::new(
            finite("pose.x_m", p.x_m)?,
            finite("pose.y_m", p.y_m)?,
            finite("pose.yaw_rad", p.yaw_rad)?,
        ),
    })
}

fn grid(info: Option<pb::GridInfo>, limits: &WireLimits) -> Result<GridGeometry, WireError> {
    let g = info.ok_or(WireError::MissingField("grid"))?;
    let cells = g.width as u64 * g.height as u64;
    if g.width > limits.max_grid_side_cells
        || g.height > limits.max_grid_side_cells
        || cells > limits.max_grid_cells
    {
        return Err(WireError::TooLarge {
            width: g.width,
            height: g.height,
            limit: limits.max_grid_side_cells,
            limit_cells: limits.max_grid_cells,
        });
    }
    if g.width == 0 || g.height == 0 {
        return Err(WireError::OutOfRange {
            field: "grid.width/height",
            value: 0.0,
        });
    }
    let resolution_m = finite("grid.resolution_m", g.resolution_m)?;
    if resolution_m <= 0.0 {
        return Err(WireError::OutOfRange {
            field: "grid.resolution_m",
            value: resolution_m,
        });
    }
    Ok(GridGeometry::new(
        g.width,
        g.height,
        resolution_m,
        WorldPoint::new(
            finite("grid.origin_x_m", g.origin_x_m)?,
            finite("grid.origin_y_m", g.origin_y_m)?,
        ),
    ))
}

fn patch(
    p: Option<pb::CellPatch>,
    geometry: &GridGeometry,
    full_frame: bool,
) -> Result<MapPatch, WireError> {
    let p = p.ok_or(WireError::MissingField("patch"))?;
    let region = CellRegion::new(p.x, p.y, p.width, p.height);
    if !region.fits_in(geometry.width, geometry.height) {
        return Err(WireError::RegionOutside {
            x: p.x,
            y: p.y,
            width: p.width,
            height: p.height,
            grid_width: geometry.width,
            grid_height: geometry.height,
        });
    }
    if full_frame && region != CellRegion::new(0, 0, geometry.width, geometry.height) {
        return Err(WireError::PartialFullFrame);
    }
    let cells = decode_cells(&p.cells, p.encoding, region.len() as u64)?;
    Ok(MapPatch { region, cells })
}

pub fn map_update(bytes: &[u8], limits: &WireLimits) -> Result<MapDelta, WireError> {
    let msg = pb::MapUpdate::decode(bytes)?;
    let robot = RobotId::new(msg.robot_id)?;
    let geometry = grid(msg.grid, limits)?;
    let patch = patch(msg.patch, &geometry, msg.full_frame)?;
    Ok(MapDelta {
        robot: Some(robot),
        seq: msg.seq,
        stamp_ns: msg.stamp_ns,
        geometry,
        patch,
        full_frame: msg.full_frame,
    })
}

pub fn joint_map_update(bytes: &[u8], limits: &WireLimits) -> Result<MapDelta, WireError> {
    let msg = pb::JointMapUpdate::decode(bytes)?;
    let geometry = grid(msg.grid, limits)?;
    let patch = patch(msg.patch, &geometry, msg.full_frame)?;
    Ok(MapDelta {
        robot: None,
        seq: msg.seq,
        stamp_ns: msg.stamp_ns,
        geometry,
        patch,
        full_frame: msg.full_frame,
    })
}

pub fn goal_assignment(bytes: &[u8], limits: &WireLimits) -> Result<GoalSet, WireError> {
    let msg = pb::GoalAssignment::decode(bytes)?;
    if msg.goals.len().max(msg.hold.len()) > limits.max_goals {
        return Err(WireError::TooManyGoals {
            got: msg.goals.len().max(msg.hold.len()),
            limit: limits.max_goals,
        });
    }
    let goals = msg
        .goals
        .into_iter()
        .map(|g| {
            let cluster_id = match g.cluster_id {
                -1 => None,
                id if id >= 0 => Some(id as u32),
                id => {
                    return Err(WireError::OutOfRange {
                        field: "goal.cluster_id",
                        value: id as f64,
                    })
                }
            };
            Ok(RobotGoal {
                robot: RobotId::new(g.robot_id)?,
                target: WorldPoint::new(finite("goal.x_m", g.x_m)?, finite("goal.y_m", g.y_m)?),
                cluster_id,
            })
        })
        .collect::<Result<_, WireError>>()?;
    Ok(GoalSet {
        decision_id: msg.decision_id,
        stamp_ns: msg.stamp_ns,
        planner: msg.planner,
        goals,
        complete: msg.complete,
        hold: msg
            .hold
            .into_iter()
            .map(RobotId::new)
            .collect::<Result<_, _>>()?,
        boundary: msg.boundary,
        joint_map_seq: msg.joint_map_seq,
    })
}

pub fn lockstep_barrier(bytes: &[u8], limits: &WireLimits) -> Result<Barrier, WireError> {
    let msg = pb::LockstepBarrier::decode(bytes)?;
    if msg.robots.len() > limits.max_goals {
        return Err(WireError::TooManyGoals {
            got: msg.robots.len(),
            limit: limits.max_goals,
        });
    }
    if msg.boundary == 0 {
        return Err(WireError::OutOfRange {
            field: "barrier.boundary",
            value: 0.0,
        });
    }
    let robots = msg
        .robots
        .into_iter()
        .map(|r| Ok((RobotId::new(r.robot_id)?, r.pose_seq, r.map_seq)))
        .collect::<Result<Vec<_>, WireError>>()?;
    Ok(Barrier {
        boundary: msg.boundary,
        step: msg.step,
        robots,
    })
}

pub fn agent_status(bytes: &[u8]) -> Result<pb::AgentStatus, WireError> {
    let msg = pb::AgentStatus::decode(bytes)?;
    RobotId::new(msg.robot_id.clone())?;
    pb::AgentState::try_from(msg.state).map_err(|_| WireError::UnknownEnum {
        field: "state",
        value: msg.state,
    })?;
    finite("distance_travelled_m", msg.distance_travelled_m)?;
    Ok(msg)
}

pub fn planner_status(bytes: &[u8]) -> Result<pb::PlannerStatus, WireError> {
    let msg = pb::PlannerStatus::decode(bytes)?;
    for (field, v) in [
        ("known_free_m2", msg.known_free_m2),
        ("coverage", msg.coverage),
        ("decision_ms_p50", msg.decision_ms_p50),
        ("decision_ms_p99", msg.decision_ms_p99),
    ] {
        finite(field, v)?;
    }
    for r in msg.robots.iter().chain(&msg.excluded) {
        RobotId::new(r.clone())?;
    }
    pb::PlannerState::try_from(msg.state).map_err(|_| WireError::UnknownEnum {
        field: "state",
        value: msg.state,
    })?;
    Ok(msg)
}

/// A validated operator command (`PlannerCommand`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ControlCommand {
    Status,
    Start,
    Pause,
    Resume,
    ReturnHome,
    Stop,
    Exclude(RobotId),
    Include(RobotId),
    SetPlanner(String),
}

/// Decodes and checks a `PlannerCommand`: a known kind, a robot id where one
/// is needed, a planner name of 1-64 characters of `[a-z0-9_-]` for
/// `SET_PLANNER`.
pub fn planner_command(bytes: &[u8]) -> Result<ControlCommand, WireError> {
    use pb::planner_command::Kind;
    let msg = pb::PlannerCommand::decode(bytes)?;
    let kind = Kind::try_from(msg.kind).map_err(|_| WireError::UnknownEnum {
        field: "kind",
        value: msg.kind,
    })?;
    Ok(match kind {
        Kind::Unspecified => {
            return Err(WireError::UnknownEnum {
                field: "kind",
                value: msg.kind,
            })
        }
        Kind::Status => ControlCommand::Status,
        Kind::Start => ControlCommand::Start,
        Kind::Pause => ControlCommand::Pause,
        Kind::Resume => ControlCommand::Resume,
        Kind::ReturnHome => ControlCommand::ReturnHome,
        Kind::Stop => ControlCommand::Stop,
        Kind::Exclude => ControlCommand::Exclude(RobotId::new(msg.robot_id)?),
        Kind::Include => ControlCommand::Include(RobotId::new(msg.robot_id)?),
        Kind::SetPlanner => {
            let ok = !msg.planner.is_empty()
                && msg.planner.len() <= 64
                && msg
                    .planner
                    .chars()
                    .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-');
            if !ok {
                return Err(WireError::PlannerName(msg.planner));
            }
            ControlCommand::SetPlanner(msg.planner)
        }
    })
}
