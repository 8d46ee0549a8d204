use std::path::PathBuf;

/// Errors of the map library.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("bad map file {path}: {reason}")]
    Format { path: PathBuf, reason: String },
    /// A map_server YAML lacks a key it must have.
    #[error("map YAML {path}: missing required key `{key}`")]
    MissingKey { path: PathBuf, key: &'static str },
    /// A map_server YAML key has a value that cannot be used.
    #[error("map YAML {path}: bad value for `{key}`: {reason}")]
    BadValue {
        path: PathBuf,
        key: &'static str,
        reason: String,
    },
    #[error("cannot decode PNG {path}: {reason}")]
    Png { path: PathBuf, reason: String },
    #[error("region {region:?} lies outside the {width} x {height} grid")]
    RegionOutside {
        region: crate::CellRegion,
        width: u32,
        height: u32,
    },
    #[error("patch holds {got} cells, its region needs {expected}")]
    PatchSize { expected: usize, got: usize },
    #[error("geometry mismatch: {0}")]
    GeometryMismatch(String),
    #[error("generator: {0}")]
    Generator(String),
}
