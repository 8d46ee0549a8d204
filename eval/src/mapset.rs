//! Map sets: `procedural:<small|medium|large>:<count>` (the worlds seeded
//! `seed .. seed + count`), `procedural:<class>:<from>..<to>` (the worlds
//! seeded `seed + from .. seed + to`: one shard of a larger set, named as in
//! the whole set, so shards run on several machines pair with a run of the
//! whole), a directory of YAML/PGM or PNG maps, or one map file.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use aim_mapping::generator::SizeClass;
use aim_mapping::mapfile::LoadOptions;
use aim_sim::World;

use crate::EvalError;

#[derive(Debug, Clone, PartialEq)]
pub enum MapSet {
    /// The worlds seeded `seed + first .. seed + first + count`.
    Procedural {
        class: SizeClass,
        first: usize,
        count: usize,
    },
    Files(Vec<PathBuf>),
}

impl MapSet {
    pub fn parse(spec: &str) -> Result<MapSet, EvalError> {
        let err = |reason: &str| EvalError::MapSet {
            spec: spec.to_owned(),
            reason: reason.to_owned(),
        };
        if let Some(rest) = spec.strip_prefix("procedural:") {
            let (class, worlds) = rest.split_once(':').ok_or_else(|| {
                err("expected procedural:<class>:<count> or procedural:<class>:<from>..<to>")
            })?;
            let class: SizeClass = class
                .parse()
                .map_err(|e: aim_mapping::MapError| err(&e.to_string()))?;
            let number = |s: &str, what: &str| {
                s.parse::<usize>()
                    .map_err(|_| err(&format!("{what} {s:?} is not a number")))
            };
            let (first, count) = match worlds.split_once("..") {
                Some((from, to)) => {
                    let (from, to) = (number(from, "from")?, number(to, "to")?);
                    if to <= from {
                        return Err(err(&format!(
                            "the range {from}..{to} holds no world (to must exceed from)"
                        )));
                    }
                    (from, to - from)
                }
                None => (0, number(worlds, "count")?),
            };
            return Ok(MapSet::Procedural {
                class,
                first,
                count,
            });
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

    /// Loads the worlds; procedural ones are seeded `seed + first, seed +
    /// first + 1, ...`.
    /// Every world of the set; a map that cannot be used is an `Err` entry
    /// naming it, so the caller can report it and go on with the others.
    pub fn worlds(&self, seed: u64) -> Vec<Result<Arc<World>, (String, EvalError)>> {
        match self {
            MapSet::Procedural {
                class,
                first,
                count,
            } => (*first as u64..(first + count) as u64)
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
                first: 0,
                count: 4
            }
        );
        assert_eq!(
            MapSet::parse("procedural:large:10..20").expect("valid"),
            MapSet::Procedural {
                class: SizeClass::Large,
                first: 10,
                count: 10
            }
        );
        for bad in [
            "procedural:large:10..10",
            "procedural:large:12..3",
            "procedural:large:..4",
            "procedural:large:2..x",
            "procedural:large:-1",
        ] {
            let e = MapSet::parse(bad).expect_err(bad).to_string();
            assert!(e.contains(bad), "{bad}: {e}");
        }
        assert!(MapSet::parse("procedural:huge:4").is_err());
        assert!(MapSet::parse("procedural:small").is_err());
        assert!(MapSet::parse("/no/such/place").is_err());
    }

    /// A shard's worlds are the whole set's, by seed and by name.
    #[test]
    fn a_range_of_worlds_is_that_part_of_the_whole_set() {
        let names = |spec: &str| -> Vec<String> {
            MapSet::parse(spec)
                .expect("valid")
                .worlds(7)
                .into_iter()
                .map(|w| w.expect("a world").name.clone())
                .collect()
        };
        let whole = names("procedural:small:4");
        assert_eq!(names("procedural:small:0..4"), whole);
        assert_eq!(names("procedural:small:2..4"), whole[2..]);
        assert_eq!(whole[3], "procedural-small-10");
        let shard = MapSet::parse("procedural:small:2..4")
            .expect("valid")
            .worlds(7);
        let full = MapSet::parse("procedural:small:4")
            .expect("valid")
            .worlds(7);
        let cells = |w: &Result<Arc<World>, (String, EvalError)>| {
            w.as_ref().expect("a world").truth.cells().to_vec()
        };
        assert_eq!(cells(&shard[1]), cells(&full[3]));
    }
}
