//! A structure-aware fuzzer for every decoder of the wire contract, on the
//! stable toolchain (no cargo-fuzz): each input is either a message built
//! field by field from edge values (NaN, infinities, zero and huge sizes,
//! unknown enum values, invalid robot ids, regions outside the grid, cell
//! bytes of the wrong length or value), such a message's encoding mutated
//! byte by byte (flips, inserts, deletes, truncation, splices), or raw
//! bytes. A decoder passes when it returns `Ok` or a typed error for every
//! input; a panic is caught, counted, and its input kept.
//!
//! Seeded (ChaCha8): the same seed and count replay the same inputs, so a
//! seed is the corpus. `aim bench fuzz` runs millions; a test runs a short
//! pass in CI.

use prost::Message;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::validate::{self, WireLimits};
use crate::{pb, WireError};

/// Every decoder of the contract, by the message it reads.
pub const TARGETS: [&str; 8] = [
    "RobotPose",
    "MapUpdate",
    "JointMapUpdate",
    "GoalAssignment",
    "LockstepBarrier",
    "AgentStatus",
    "PlannerStatus",
    "PlannerCommand",
];

/// What one target did with its inputs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FuzzReport {
    pub target: &'static str,
    pub inputs: u64,
    pub accepted: u64,
    pub rejected: u64,
    pub panics: u64,
    /// The first input that panicked (to replay and fix).
    pub first_panic: Option<Vec<u8>>,
}

fn decode(target: &str, bytes: &[u8], limits: &WireLimits) -> Result<(), WireError> {
    match target {
        "RobotPose" => validate::pose(bytes).map(drop),
        "MapUpdate" => validate::map_update(bytes, limits).map(drop),
        "JointMapUpdate" => validate::joint_map_update(bytes, limits).map(drop),
        "GoalAssignment" => validate::goal_assignment(bytes, limits).map(drop),
        "LockstepBarrier" => validate::lockstep_barrier(bytes, limits).map(drop),
        "AgentStatus" => validate::agent_status(bytes).map(drop),
        "PlannerCommand" => validate::planner_command(bytes).map(drop),
        _ => validate::planner_status(bytes).map(drop),
    }
}

/// Runs `inputs` inputs against `target` from `seed`.
pub fn run(target: &'static str, seed: u64, inputs: u64) -> FuzzReport {
    // Small limits make the size checks bite without big allocations.
    let limits = WireLimits {
        max_grid_side_cells: 512,
        max_grid_cells: 512 * 512,
        max_goals: 64,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ fnv1a(target));
    let mut report = FuzzReport {
        target,
        ..FuzzReport::default()
    };
    let previous_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    for _ in 0..inputs {
        let bytes = input(target, &mut rng);
        let outcome = std::panic::catch_unwind(|| decode(target, &bytes, &limits));
        report.inputs += 1;
        match outcome {
            Ok(Ok(())) => report.accepted += 1,
            Ok(Err(_)) => report.rejected += 1,
            Err(_) => {
                report.panics += 1;
                report.first_panic.get_or_insert(bytes);
            }
        }
    }
    std::panic::set_hook(previous_hook);
    report
}

/// FNV-1a of the target's name: each target gets its own input stream.
fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// One input: a structured message (40 %), a mutated one (50 %), or raw
/// bytes (10 %).
fn input(target: &str, rng: &mut ChaCha8Rng) -> Vec<u8> {
    let roll = rng.random_range(0..10);
    if roll == 0 {
        let n = rng.random_range(0..512);
        return (0..n).map(|_| rng.random()).collect();
    }
    let msg = structured(target, rng);
    if roll < 5 {
        return msg;
    }
    mutate(msg, rng)
}

/// `b` with 1 to 7 random byte-level edits (also used for config files).
pub fn mutate(mut b: Vec<u8>, rng: &mut ChaCha8Rng) -> Vec<u8> {
    for _ in 0..rng.random_range(1..8) {
        match rng.random_range(0..6) {
            0 if !b.is_empty() => {
                let i = rng.random_range(0..b.len());
                b[i] ^= 1 << rng.random_range(0..8);
            }
            1 if !b.is_empty() => {
                let i = rng.random_range(0..b.len());
                b[i] = rng.random();
            }
            2 => {
                let i = rng.random_range(0..=b.len());
                b.insert(i, rng.random());
            }
            3 if !b.is_empty() => {
                let i = rng.random_range(0..b.len());
                b.remove(i);
            }
            4 => {
                let keep = rng.random_range(0..=b.len());
                b.truncate(keep);
            }
            _ if !b.is_empty() => {
                // Splice a copy of one part somewhere else.
                let a = rng.random_range(0..b.len());
                let len = rng.random_range(0..=(b.len() - a).min(32));
                let part = b[a..a + len].to_vec();
                let at = rng.random_range(0..=b.len());
                b.splice(at..at, part);
            }
            _ => {}
        }
    }
    b
}

fn float(rng: &mut ChaCha8Rng) -> f64 {
    const EDGES: [f64; 9] = [
        0.0,
        -0.0,
        1.0,
        -1.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        1e308,
        f64::MIN_POSITIVE,
    ];
    if rng.random_bool(0.3) {
        EDGES[rng.random_range(0..EDGES.len())]
    } else {
        rng.random_range(-100.0..100.0)
    }
}

fn uint(rng: &mut ChaCha8Rng) -> u64 {
    const EDGES: [u64; 7] = [0, 1, 2, 63, 64, u32::MAX as u64, u64::MAX];
    if rng.random_bool(0.3) {
        EDGES[rng.random_range(0..EDGES.len())]
    } else {
        rng.random_range(0..1000)
    }
}

fn side(rng: &mut ChaCha8Rng) -> u32 {
    const EDGES: [u32; 6] = [0, 1, 2, 512, 513, u32::MAX];
    if rng.random_bool(0.2) {
        EDGES[rng.random_range(0..EDGES.len())]
    } else {
        rng.random_range(1..40)
    }
}

fn id(rng: &mut ChaCha8Rng) -> String {
    const CHARS: &[u8] = b"abcXYZ019_-/ .*$\xc3\xa9";
    match rng.random_range(0..8) {
        0 => String::new(),
        1 => "r".repeat(rng.random_range(60..70)),
        _ => {
            let n = rng.random_range(1..12);
            let bytes: Vec<u8> = (0..n)
                .map(|_| CHARS[rng.random_range(0..CHARS.len())])
                .collect();
            String::from_utf8_lossy(&bytes).into_owned()
        }
    }
}

fn pose(rng: &mut ChaCha8Rng) -> Option<pb::Pose2D> {
    rng.random_bool(0.9).then(|| pb::Pose2D {
        x_m: float(rng),
        y_m: float(rng),
        yaw_rad: float(rng),
    })
}

fn grid(rng: &mut ChaCha8Rng) -> Option<pb::GridInfo> {
    rng.random_bool(0.9).then(|| pb::GridInfo {
        width: side(rng),
        height: side(rng),
        resolution_m: if rng.random_bool(0.8) {
            0.05
        } else {
            float(rng)
        },
        origin_x_m: float(rng),
        origin_y_m: float(rng),
    })
}

/// A patch whose cells sometimes match its region and encoding exactly.
fn patch(rng: &mut ChaCha8Rng, grid: Option<&pb::GridInfo>) -> Option<pb::CellPatch> {
    if rng.random_bool(0.05) {
        return None;
    }
    let (gw, gh) = grid.map_or((8, 8), |g| (g.width.min(64), g.height.min(64)));
    let full = rng.random_bool(0.3);
    let (x, y, w, h) = if full {
        (0, 0, gw, gh)
    } else {
        let w = rng.random_range(0..=gw.max(1));
        let h = rng.random_range(0..=gh.max(1));
        (rng.random_range(0..=gw), rng.random_range(0..=gh), w, h)
    };
    let encoding = match rng.random_range(0..10) {
        0 => rng.random_range(-3..6),
        1..=5 => pb::CellEncoding::RosI8 as i32,
        _ => pb::CellEncoding::RleRosI8 as i32,
    };
    let n = (w as usize) * (h as usize);
    let value = |rng: &mut ChaCha8Rng| -> u8 {
        match rng.random_range(0..20) {
            0 => rng.random(),
            1..=6 => 0xFF,
            7..=13 => 0,
            _ => 100,
        }
    };
    let cells = if encoding == pb::CellEncoding::RleRosI8 as i32 {
        let mut out = Vec::new();
        let mut left = n as u64;
        while left > 0 && out.len() < 4096 {
            let run = if rng.random_bool(0.05) {
                uint(rng)
            } else {
                rng.random_range(1..=left)
            };
            let mut v = run;
            loop {
                let byte = (v & 0x7F) as u8;
                v >>= 7;
                out.push(if v > 0 { byte | 0x80 } else { byte });
                if v == 0 {
                    break;
                }
            }
            out.push(value(rng));
            left = left.saturating_sub(run);
        }
        out
    } else {
        let len = if rng.random_bool(0.8) {
            n
        } else {
            rng.random_range(0..n + 3)
        };
        (0..len.min(64 * 64)).map(|_| value(rng)).collect()
    };
    Some(pb::CellPatch {
        x,
        y,
        width: w,
        height: h,
        encoding,
        cells,
    })
}

fn structured(target: &str, rng: &mut ChaCha8Rng) -> Vec<u8> {
    match target {
        "RobotPose" => pb::RobotPose {
            robot_id: id(rng),
            seq: uint(rng),
            stamp_ns: uint(rng),
            pose: pose(rng),
        }
        .encode_to_vec(),
        "MapUpdate" => {
            let g = grid(rng);
            pb::MapUpdate {
                robot_id: id(rng),
                seq: uint(rng),
                stamp_ns: uint(rng),
                patch: patch(rng, g.as_ref()),
                grid: g,
                full_frame: rng.random_bool(0.3),
            }
            .encode_to_vec()
        }
        "JointMapUpdate" => {
            let g = grid(rng);
            pb::JointMapUpdate {
                seq: uint(rng),
                stamp_ns: uint(rng),
                patch: patch(rng, g.as_ref()),
                grid: g,
                full_frame: rng.random_bool(0.3),
            }
            .encode_to_vec()
        }
        "GoalAssignment" => pb::GoalAssignment {
            decision_id: uint(rng),
            stamp_ns: uint(rng),
            planner: id(rng),
            goals: (0..rng.random_range(0..80))
                .map(|_| pb::Goal {
                    robot_id: id(rng),
                    x_m: float(rng),
                    y_m: float(rng),
                    cluster_id: rng.random_range(-3..40),
                })
                .collect(),
            complete: rng.random(),
            boundary: uint(rng),
            joint_map_seq: uint(rng),
            hold: (0..rng.random_range(0..5)).map(|_| id(rng)).collect(),
        }
        .encode_to_vec(),
        "PlannerCommand" => pb::PlannerCommand {
            kind: rng.random_range(-2..12),
            robot_id: id(rng),
            planner: id(rng),
        }
        .encode_to_vec(),
        "LockstepBarrier" => pb::LockstepBarrier {
            boundary: uint(rng),
            stamp_ns: uint(rng),
            step: uint(rng),
            robots: (0..rng.random_range(0..80))
                .map(|_| pb::BarrierRobot {
                    robot_id: id(rng),
                    pose_seq: uint(rng),
                    map_seq: uint(rng),
                })
                .collect(),
        }
        .encode_to_vec(),
        "AgentStatus" => pb::AgentStatus {
            robot_id: id(rng),
            seq: uint(rng),
            stamp_ns: uint(rng),
            state: rng.random_range(-2..7),
            goal_decision_id: uint(rng),
            distance_travelled_m: float(rng),
            steps: uint(rng),
            map_updates_sent: uint(rng),
            messages_rejected: uint(rng),
            planner_alive: rng.random(),
        }
        .encode_to_vec(),
        _ => pb::PlannerStatus {
            seq: uint(rng),
            stamp_ns: uint(rng),
            planner: id(rng),
            robots: (0..rng.random_range(0..5)).map(|_| id(rng)).collect(),
            known_free_m2: float(rng),
            coverage: float(rng),
            frontier_clusters: rng.random(),
            decisions: uint(rng),
            decision_ms_p50: float(rng),
            decision_ms_p99: float(rng),
            counters: (0..rng.random_range(0..5))
                .map(|_| pb::Counter {
                    name: id(rng),
                    value: uint(rng),
                })
                .collect(),
            complete: rng.random(),
            goal_overrides: uint(rng),
            given_up_cells: uint(rng),
            mission: uint(rng),
            state: rng.random_range(-2..7),
            excluded: (0..rng.random_range(0..5)).map(|_| id(rng)).collect(),
            exploration_done_ns: uint(rng),
            fallback_decisions: uint(rng),
        }
        .encode_to_vec(),
    }
}
