//! What a run looks like, derived from the wire alone: the joint map (from
//! the planner's `JointMapUpdate`s), each robot's pose and trail (its
//! `RobotPose`s), its current goal (the last `GoalAssignment`) and the
//! frontier clusters of the joint map (Algorithm 1 on its frontier cells),
//! as Foxglove messages in the fleet frame.

use std::collections::{BTreeMap, VecDeque};

use aim_mapping::analysis::AnalysisConfig;
use aim_mapping::{CellState, OccupancyGrid, Pose2, WorldPoint};
use aim_proto::keys::WireMessage;
use aim_proto::{validate, RobotId, WireError, WireLimits};
use foxglove::messages::{
    line_primitive, packed_element_field::NumericType, ArrowPrimitive, Color, CubePrimitive, Grid,
    LinePrimitive, PackedElementField, Point3, Pose, Quaternion, SceneEntity, SceneUpdate,
    SpherePrimitive, TextPrimitive, Timestamp, Vector2, Vector3,
};

/// The frame every derived message is in: the fleet frame of the wire.
pub const FRAME: &str = "map";
/// Points kept per robot trail (the oldest are dropped: bounded memory).
pub const TRAIL_POINTS: usize = 4096;
/// A trail gets a new point once the robot moved this far, metres.
const TRAIL_STEP_M: f64 = 0.05;

/// RGBA of unknown, free and occupied cells in the derived grid.
const UNKNOWN_RGBA: [u8; 4] = [120, 120, 120, 70];
const FREE_RGBA: [u8; 4] = [235, 235, 235, 255];
const OCCUPIED_RGBA: [u8; 4] = [25, 25, 25, 255];

/// One colour per robot, in robot order (repeats after eight).
const PALETTE: [(f64, f64, f64); 8] = [
    (0.12, 0.47, 0.71),
    (1.0, 0.5, 0.05),
    (0.17, 0.63, 0.17),
    (0.84, 0.15, 0.16),
    (0.58, 0.4, 0.74),
    (0.55, 0.34, 0.29),
    (0.89, 0.47, 0.76),
    (0.09, 0.75, 0.81),
];

#[derive(Debug, Default)]
struct RobotTrack {
    pose: Option<Pose2>,
    trail: VecDeque<WorldPoint>,
    goal: Option<WorldPoint>,
    holding: bool,
}

/// Why a message changed nothing.
#[derive(Debug, thiserror::Error)]
pub enum Rejected {
    #[error(transparent)]
    Wire(#[from] WireError),
    #[error("joint map patch does not fit its grid: {0}")]
    Map(#[from] aim_mapping::MapError),
}

/// What changed with a message.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Changed {
    pub map: bool,
    pub scene: bool,
}

/// The derived state of one fleet's run.
#[derive(Debug)]
pub struct FleetScene {
    limits: WireLimits,
    r_clus_m: f64,
    joint: Option<OccupancyGrid>,
    /// Frontier cluster centres and sizes of the joint map as of the last
    /// [`FleetScene::refresh_clusters`].
    clusters: Vec<(WorldPoint, usize)>,
    robots: BTreeMap<RobotId, RobotTrack>,
}

impl Default for FleetScene {
    fn default() -> Self {
        Self::new(WireLimits::default(), AnalysisConfig::default().r_clus_m)
    }
}

impl FleetScene {
    pub fn new(limits: WireLimits, r_clus_m: f64) -> Self {
        Self {
            limits,
            r_clus_m,
            joint: None,
            clusters: Vec::new(),
            robots: BTreeMap::new(),
        }
    }

    /// Takes one wire message; a message that does not validate changes
    /// nothing and is returned as the error.
    pub fn observe(&mut self, kind: WireMessage, payload: &[u8]) -> Result<Changed, Rejected> {
        match kind {
            WireMessage::RobotPose => {
                let p = validate::pose(payload)?;
                let track = self.robots.entry(p.robot).or_default();
                track.pose = Some(p.pose);
                let here = p.pose.position();
                if track
                    .trail
                    .back()
                    .is_none_or(|last| last.distance_m(here) >= TRAIL_STEP_M)
                {
                    track.trail.push_back(here);
                    if track.trail.len() > TRAIL_POINTS {
                        track.trail.pop_front();
                    }
                }
                Ok(Changed {
                    scene: true,
                    ..Changed::default()
                })
            }
            WireMessage::GoalAssignment => {
                let set = validate::goal_assignment(payload, &self.limits)?;
                for track in self.robots.values_mut() {
                    track.goal = None;
                    track.holding = false;
                }
                for g in set.goals {
                    self.robots.entry(g.robot).or_default().goal = Some(g.target);
                }
                for r in set.hold {
                    self.robots.entry(r).or_default().holding = true;
                }
                Ok(Changed {
                    scene: true,
                    ..Changed::default()
                })
            }
            WireMessage::JointMapUpdate => {
                let d = validate::joint_map_update(payload, &self.limits)?;
                let grid = match &mut self.joint {
                    Some(g) if *g.geometry() == d.geometry => g,
                    joint => joint.insert(OccupancyGrid::unknown(d.geometry)),
                };
                grid.write_patch(&d.patch)?;
                Ok(Changed {
                    map: true,
                    ..Changed::default()
                })
            }
            _ => Ok(Changed::default()),
        }
    }

    /// Recomputes the frontier clusters of the joint map.
    pub fn refresh_clusters(&mut self) {
        let Some(grid) = &self.joint else {
            self.clusters.clear();
            return;
        };
        let g = *grid.geometry();
        let cells = aim_mapping::frontier::frontier_cells(grid);
        self.clusters = aim_mapping::cluster::cluster_frontiers(&g, &cells, self.r_clus_m)
            .iter()
            .map(|c| (g.center_of(c.center), c.size()))
            .collect();
    }

    pub fn robots(&self) -> impl Iterator<Item = &RobotId> {
        self.robots.keys()
    }

    pub fn joint_map(&self) -> Option<&OccupancyGrid> {
        self.joint.as_ref()
    }

    pub fn clusters(&self) -> &[(WorldPoint, usize)] {
        &self.clusters
    }

    /// The joint map as a `foxglove.Grid` with `red`, `green`, `blue` and
    /// `alpha` fields (Foxglove's 3D panel colours it as it is).
    pub fn grid(&self, stamp_ns: u64) -> Option<Grid> {
        let grid = self.joint.as_ref()?;
        let g = grid.geometry();
        let mut data = Vec::with_capacity(grid.cells().len() * 4);
        for c in grid.cells() {
            data.extend_from_slice(match c {
                CellState::Unknown => &UNKNOWN_RGBA,
                CellState::Free => &FREE_RGBA,
                CellState::Occupied => &OCCUPIED_RGBA,
            });
        }
        let field = |name: &str, offset| PackedElementField {
            name: name.into(),
            offset,
            r#type: NumericType::Uint8 as i32,
        };
        Some(Grid {
            timestamp: Some(timestamp(stamp_ns)),
            frame_id: FRAME.into(),
            pose: Some(pose(g.origin.x_m, g.origin.y_m, 0.0, 0.0)),
            column_count: g.width,
            cell_size: Some(Vector2 {
                x: g.resolution_m,
                y: g.resolution_m,
            }),
            row_stride: g.width * 4,
            cell_stride: 4,
            fields: vec![
                field("red", 0),
                field("green", 1),
                field("blue", 2),
                field("alpha", 3),
            ],
            data: data.into(),
        })
    }

    /// Robots (arrow and name), trails, goals (a sphere and a line from the
    /// robot) and frontier clusters (a cube per cluster centre, larger for
    /// more cells) as one `foxglove.SceneUpdate`; entity ids are stable, so
    /// each update replaces the last.
    pub fn scene(&self, stamp_ns: u64) -> SceneUpdate {
        let ts = Some(timestamp(stamp_ns));
        let entity = |id: String| SceneEntity {
            timestamp: ts,
            frame_id: FRAME.into(),
            id,
            ..SceneEntity::default()
        };
        let mut entities = Vec::with_capacity(self.robots.len() + 1);
        for (i, (robot, track)) in self.robots.iter().enumerate() {
            let (r, g, b) = PALETTE[i % PALETTE.len()];
            let color = Color { r, g, b, a: 1.0 };
            let mut e = entity(format!("robot/{robot}"));
            if let Some(p) = track.pose {
                e.arrows.push(ArrowPrimitive {
                    pose: Some(pose(p.x_m, p.y_m, 0.05, p.yaw_rad)),
                    shaft_length: 0.5,
                    shaft_diameter: 0.12,
                    head_length: 0.3,
                    head_diameter: 0.3,
                    color: Some(color),
                });
                e.texts.push(TextPrimitive {
                    pose: Some(pose(p.x_m, p.y_m, 0.6, 0.0)),
                    billboard: true,
                    font_size: 14.0,
                    scale_invariant: true,
                    color: Some(color),
                    text: if track.holding {
                        format!("{robot} (holding)")
                    } else {
                        robot.to_string()
                    },
                });
                if let Some(goal) = track.goal {
                    e.lines.push(LinePrimitive {
                        r#type: line_primitive::Type::LineList as i32,
                        thickness: 0.04,
                        points: vec![point(p.position(), 0.02), point(goal, 0.02)],
                        color: Some(Color { a: 0.6, ..color }),
                        ..LinePrimitive::default()
                    });
                }
            }
            if let Some(goal) = track.goal {
                e.spheres.push(SpherePrimitive {
                    pose: Some(pose(goal.x_m, goal.y_m, 0.1, 0.0)),
                    size: Some(Vector3 {
                        x: 0.4,
                        y: 0.4,
                        z: 0.4,
                    }),
                    color: Some(color),
                });
            }
            if track.trail.len() > 1 {
                e.lines.push(LinePrimitive {
                    r#type: line_primitive::Type::LineStrip as i32,
                    thickness: 0.06,
                    points: track.trail.iter().map(|&q| point(q, 0.01)).collect(),
                    color: Some(Color { a: 0.8, ..color }),
                    ..LinePrimitive::default()
                });
            }
            entities.push(e);
        }
        let mut frontiers = entity("frontiers".into());
        for &(c, size) in &self.clusters {
            let s = 0.15 + 0.05 * (size as f64).sqrt().min(6.0);
            frontiers.cubes.push(CubePrimitive {
                pose: Some(pose(c.x_m, c.y_m, s / 2.0, 0.0)),
                size: Some(Vector3 { x: s, y: s, z: s }),
                color: Some(Color {
                    r: 1.0,
                    g: 0.6,
                    b: 0.0,
                    a: 0.9,
                }),
            });
        }
        entities.push(frontiers);
        SceneUpdate {
            deletions: Vec::new(),
            entities,
        }
    }
}

fn timestamp(stamp_ns: u64) -> Timestamp {
    let sec = u32::try_from(stamp_ns / 1_000_000_000).unwrap_or(u32::MAX);
    Timestamp::new(sec, (stamp_ns % 1_000_000_000) as u32)
}

fn point(p: WorldPoint, z: f64) -> Point3 {
    Point3 {
        x: p.x_m,
        y: p.y_m,
        z,
    }
}

fn pose(x: f64, y: f64, z: f64, yaw_rad: f64) -> Pose {
    Pose {
        position: Some(Vector3 { x, y, z }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: (yaw_rad / 2.0).sin(),
            w: (yaw_rad / 2.0).cos(),
        }),
    }
}
