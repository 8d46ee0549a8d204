//! Map sets: `procedural:<small|medium|large>:<count>`, a directory of
//! YAML/PGM or PNG maps, or one map file.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use aim_mapping::generator::SizeClass;
use aim_mapping::mapfile::LoadOptions;
use aim_sim::World;

use crate::EvalError;

#[derive(Debug, Clone, PartialEq)]
pub enum MapSet {
    Procedural { class: SizeClass, count: usize },
    Files(Vec<PathBuf>),
}

impl MapSet {
    pub fn parse(spec: &str) -> Result<MapSet, EvalError> {
        let err = |reason: &str| EvalError::MapSet {
            spec: spec.to_owned(),
            reason: reason.to_owned(),
        };
        if let Some(rest) = spec.strip_prefix("procedural:") {
            let (class, count) = rest
                .split_once(':')
                .ok_or_else(|| err("expected procedural:<class>:<count>"))?;
            let class: SizeClass = class
                .parse()
                .map_err(|e: aim_mapping::MapError| err(&e.to_string()))?;
            let count = count.parse().map_err(|_| err("count is not a number"))?;
            return Ok(MapSet::Procedural { class, count });
        }
        let path = Path::new(spec);
        if path.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(path)
                .map_err(|e| err(&e.to_string()))?
                .flatten()
                .map(|e| e.path())
                .filter(|p| {
                    matches!(
                        p.extension().and_then(|e| e.to_str()),
                        Some("png" | "yaml" | "yml")
                    )
                })
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(err("no .png, .yaml or .yml maps in the directory"));
            }
            return Ok(MapSet::Files(files));
        }
        if path.is_file() {
            return Ok(MapSet::Files(vec![path.to_owned()]));
        }
        Err(err(
            "neither procedural:<class>:<count>, a directory nor a map file",
        ))
    }

    /// Loads the worlds; procedural ones are seeded `seed, seed + 1, ...`.
    /// Every world of the set; a map that cannot be used is an `Err` entry
    /// naming it, so the caller can report it and go on with the others.
    pub fn worlds(&self, seed: u64) -> Vec<Result<Arc<World>, (String, EvalError)>> {
        match self {
            MapSet::Procedural { class, count } => (0..*count as u64)
                .map(|k| {
                    World::procedural(*class, seed + k)
                        .map(Arc::new)
                        .map_err(|e| (format!("procedural-{class}-{}", seed + k), e.into()))
                })
                .collect(),
            MapSet::Files(files) => files
                .iter()
                .map(|f| {
                    World::from_file(f, LoadOptions::default())
                        .map(Arc::new)
                        .map_err(|e| (f.display().to_string(), e.into()))
                })
                .collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse() {
        assert_eq!(
            MapSet::parse("procedural:medium:4").expect("valid"),
            MapSet::Procedural {
                class: SizeClass::Medium,
                count: 4
            }
        );
        assert!(MapSet::parse("procedural:huge:4").is_err());
        assert!(MapSet::parse("procedural:small").is_err());
        assert!(MapSet::parse("/no/such/place").is_err());
    }
}
