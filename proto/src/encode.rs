//! Domain types to wire messages.

use aim_mapping::{CellRegion, GridGeometry, MapPatch, Pose2};

use aim_mapping::CellState;
use prost::encoding::{encode_key, encode_varint, encoded_len_varint, key_len, WireType};
use prost::Message;

use crate::cells::{encode_cells, encoded_cells_len, write_cells};
use crate::pb;
use crate::{GoalSet, RobotId};

pub fn grid_info(g: &GridGeometry) -> pb::GridInfo {
    pb::GridInfo {
        width: g.width,
        height: g.height,
        resolution_m: g.resolution_m,
        origin_x_m: g.origin.x_m,
        origin_y_m: g.origin.y_m,
    }
}

pub fn cell_patch(patch: &MapPatch, encoding: pb::CellEncoding) -> pb::CellPatch {
    pb::CellPatch {
        cells: encode_cells(&patch.cells, encoding),
        ..patch_head(patch, encoding)
    }
}

pub fn robot_pose(robot: &RobotId, seq: u64, stamp_ns: u64, pose: Pose2) -> pb::RobotPose {
    pb::RobotPose {
        robot_id: robot.to_string(),
        seq,
        stamp_ns,
        pose: Some(pb::Pose2D {
            x_m: pose.x_m,
            y_m: pose.y_m,
            yaw_rad: pose.yaw_rad,
        }),
    }
}

pub struct MapUpdateParts<'a> {
    pub seq: u64,
    pub stamp_ns: u64,
    pub geometry: &'a GridGeometry,
    pub patch: &'a MapPatch,
    pub full_frame: bool,
    pub encoding: pb::CellEncoding,
}

pub fn map_update(robot: &RobotId, parts: MapUpdateParts<'_>) -> pb::MapUpdate {
    pb::MapUpdate {
        patch: Some(cell_patch(parts.patch, parts.encoding)),
        ..map_update_head(robot, &parts)
    }
}

pub fn joint_map_update(parts: MapUpdateParts<'_>) -> pb::JointMapUpdate {
    pb::JointMapUpdate {
        patch: Some(cell_patch(parts.patch, parts.encoding)),
        ..joint_map_update_head(&parts)
    }
}

/// A `MapUpdate` without its patch.
fn map_update_head(robot: &RobotId, parts: &MapUpdateParts<'_>) -> pb::MapUpdate {
    pb::MapUpdate {
        robot_id: robot.to_string(),
        seq: parts.seq,
        stamp_ns: parts.stamp_ns,
        grid: Some(grid_info(parts.geometry)),
        patch: None,
        full_frame: parts.full_frame,
    }
}

/// A `JointMapUpdate` without its patch.
fn joint_map_update_head(parts: &MapUpdateParts<'_>) -> pb::JointMapUpdate {
    pb::JointMapUpdate {
        seq: parts.seq,
        stamp_ns: parts.stamp_ns,
        grid: Some(grid_info(parts.geometry)),
        patch: None,
        full_frame: parts.full_frame,
    }
}

/// A map message (`MapUpdate` or `JointMapUpdate`) written straight into the
/// transport's buffer: the header fields through prost, then the patch with
/// its cells encoded from the map patch into the buffer, with no encoded copy
/// of the cells in between ([`map_update`] builds that copy first). The bytes
/// decode to the same message (the patch field comes last, which protobuf
/// allows).
pub struct PatchMessage<'a, M> {
    /// The message without its patch.
    head: M,
    /// Field number of the patch in `M`.
    patch_field: u32,
    /// The patch without its cells.
    patch_head: pb::CellPatch,
    cells: &'a [CellState],
    encoding: pb::CellEncoding,
    cells_len: usize,
}

/// `CellPatch.cells`.
const CELLS_FIELD: u32 = 6;

impl<'a, M: Message> PatchMessage<'a, M> {
    /// `head` (the message without its patch) with `parts`' patch as field
    /// `patch_field`.
    fn new(head: M, patch_field: u32, parts: MapUpdateParts<'a>) -> Self {
        Self {
            head,
            patch_field,
            patch_head: patch_head(parts.patch, parts.encoding),
            cells: &parts.patch.cells,
            encoding: parts.encoding,
            cells_len: encoded_cells_len(&parts.patch.cells, parts.encoding),
        }
    }

    fn patch_len(&self) -> usize {
        self.patch_head.encoded_len()
            + key_len(CELLS_FIELD)
            + encoded_len_varint(self.cells_len as u64)
            + self.cells_len
    }

    pub fn encoded_len(&self) -> usize {
        let patch = self.patch_len();
        self.head.encoded_len()
            + key_len(self.patch_field)
            + encoded_len_varint(patch as u64)
            + patch
    }

    /// Writes exactly [`PatchMessage::encoded_len`] bytes.
    pub fn encode_raw(&self, buf: &mut impl prost::bytes::BufMut) {
        self.head.encode_raw(buf);
        encode_key(self.patch_field, WireType::LengthDelimited, buf);
        encode_varint(self.patch_len() as u64, buf);
        self.patch_head.encode_raw(buf);
        encode_key(CELLS_FIELD, WireType::LengthDelimited, buf);
        encode_varint(self.cells_len as u64, buf);
        write_cells(self.cells, self.encoding, buf);
    }
}

fn patch_head(patch: &MapPatch, encoding: pb::CellEncoding) -> pb::CellPatch {
    let CellRegion {
        x,
        y,
        width,
        height,
    } = patch.region;
    pb::CellPatch {
        x,
        y,
        width,
        height,
        encoding: encoding as i32,
        cells: Vec::new(),
    }
}

/// [`map_update`], written straight into the transport's buffer.
pub fn map_update_message<'a>(
    robot: &RobotId,
    parts: MapUpdateParts<'a>,
) -> PatchMessage<'a, pb::MapUpdate> {
    PatchMessage::new(map_update_head(robot, &parts), 5, parts)
}

/// [`joint_map_update`], written straight into the transport's buffer.
pub fn joint_map_update_message(parts: MapUpdateParts<'_>) -> PatchMessage<'_, pb::JointMapUpdate> {
    PatchMessage::new(joint_map_update_head(&parts), 4, parts)
}

pub fn goal_assignment(set: &GoalSet) -> pb::GoalAssignment {
    pb::GoalAssignment {
        decision_id: set.decision_id,
        stamp_ns: set.stamp_ns,
        planner: set.planner.clone(),
        goals: set
            .goals
            .iter()
            .map(|g| pb::Goal {
                robot_id: g.robot.to_string(),
                x_m: g.target.x_m,
                y_m: g.target.y_m,
                cluster_id: g.cluster_id.map_or(-1, |c| c as i32),
            })
            .collect(),
        complete: set.complete,
        boundary: set.boundary,
        joint_map_seq: set.joint_map_seq,
        hold: set.hold.iter().map(ToString::to_string).collect(),
    }
}

pub fn lockstep_barrier(b: &crate::validate::Barrier, stamp_ns: u64) -> pb::LockstepBarrier {
    pb::LockstepBarrier {
        boundary: b.boundary,
        stamp_ns,
        step: b.step,
        robots: b
            .robots
            .iter()
            .map(|(id, pose_seq, map_seq)| pb::BarrierRobot {
                robot_id: id.to_string(),
                pose_seq: *pose_seq,
                map_seq: *map_seq,
            })
            .collect(),
    }
}
