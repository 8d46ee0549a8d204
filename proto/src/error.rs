/// Why a received message was rejected. [`WireError::kind`] names the class for
/// counters.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WireError {
    #[error("protobuf decode failed: {0}")]
    Decode(#[from] prost::DecodeError),
    #[error("missing field `{0}`")]
    MissingField(&'static str),
    #[error("field `{0}` is not finite")]
    NonFinite(&'static str),
    #[error("field `{field}` = {value} is out of range")]
    OutOfRange { field: &'static str, value: f64 },
    #[error(
        "grid {width} x {height} exceeds the limit of {limit} cells per side / {limit_cells} cells"
    )]
    TooLarge {
        width: u32,
        height: u32,
        limit: u32,
        limit_cells: u64,
    },
    #[error("unknown cell encoding {0}")]
    UnknownEncoding(i32),
    #[error("cell count {got} does not equal width x height = {expected}")]
    CellCount { expected: u64, got: u64 },
    #[error("invalid cell value {0} (expected -1, 0 or 100)")]
    CellValue(i8),
    #[error("malformed run-length data: {0}")]
    RunLength(&'static str),
    #[error(
        "region x={x} y={y} {width} x {height} lies outside the {grid_width} x {grid_height} grid"
    )]
    RegionOutside {
        x: u32,
        y: u32,
        width: u32,
        height: u32,
        grid_width: u32,
        grid_height: u32,
    },
    #[error("full frame region does not cover the whole grid")]
    PartialFullFrame,
    #[error("invalid robot id {0:?} (1-64 characters of [A-Za-z0-9_-])")]
    RobotId(String),
    #[error("too many goals: {got} > {limit}")]
    TooManyGoals { got: usize, limit: usize },
    #[error("unknown enum value {value} for `{field}`")]
    UnknownEnum { field: &'static str, value: i32 },
    #[error("invalid planner name {0:?} (1-64 characters of [a-z0-9_-])")]
    PlannerName(String),
}

impl WireError {
    /// A short stable name of the rejection class, for counters and logs.
    pub fn kind(&self) -> &'static str {
        match self {
            WireError::Decode(_) => "decode",
            WireError::MissingField(_) => "missing_field",
            WireError::NonFinite(_) => "non_finite",
            WireError::OutOfRange { .. } => "out_of_range",
            WireError::TooLarge { .. } => "too_large",
            WireError::UnknownEncoding(_) => "unknown_encoding",
            WireError::CellCount { .. } => "cell_count",
            WireError::CellValue(_) => "cell_value",
            WireError::RunLength(_) => "run_length",
            WireError::RegionOutside { .. } => "region_outside",
            WireError::PartialFullFrame => "partial_full_frame",
            WireError::RobotId(_) => "robot_id",
            WireError::TooManyGoals { .. } => "too_many_goals",
            WireError::UnknownEnum { .. } => "unknown_enum",
            WireError::PlannerName(_) => "planner_name",
        }
    }
}
