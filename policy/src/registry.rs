//! Planners by name: the classical ones, plus learned ones backed by model
//! files (`aim` and `ncm` by default, or any label given a model path).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::Arc;

use aim_planners::{Planner, PlannerConfig, PlannerError, PlannerFactory};

use crate::{AimPlanner, Policy, PolicyError};

/// Learned planners known by label.
#[derive(Default, Clone)]
pub struct Registry {
    models: BTreeMap<String, Arc<Policy>>,
}

/// Where a learned planner's weights come from.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSpec {
    pub label: String,
    pub weights: PathBuf,
}

impl std::str::FromStr for ModelSpec {
    type Err = String;
    /// `LABEL=PATH`.
    fn from_str(s: &str) -> Result<Self, String> {
        let (label, path) = s
            .split_once('=')
            .ok_or_else(|| format!("expected LABEL=PATH.safetensors, got {s:?}"))?;
        if label.is_empty() || path.is_empty() {
            return Err(format!("expected LABEL=PATH.safetensors, got {s:?}"));
        }
        Ok(Self {
            label: label.to_owned(),
            weights: PathBuf::from(path),
        })
    }
}

/// The models shipped in the binary: `policy/models/<label>.safetensors`
/// and `.json`, for `aim` and `ncm`.
const SHIPPED: [(&str, &[u8], &str); 2] = [
    (
        "aim",
        include_bytes!("../models/aim.safetensors"),
        include_str!("../models/aim.json"),
    ),
    (
        "ncm",
        include_bytes!("../models/ncm.safetensors"),
        include_str!("../models/ncm.json"),
    ),
];

/// Names of the learned planners that have a shipped model.
pub fn shipped_names() -> impl Iterator<Item = &'static str> {
    SHIPPED.iter().map(|(label, _, _)| *label)
}

/// The shipped model of `label`, if there is one.
pub fn shipped(label: &str) -> Option<Result<Policy, PolicyError>> {
    SHIPPED
        .iter()
        .find(|(l, _, _)| *l == label)
        .map(|(_, weights, meta)| Policy::from_bytes(weights, meta))
}

impl Registry {
    /// Registers `specs`; `aim` and `ncm` fall back to the shipped models
    /// when they are asked for in `wanted` and not given.
    pub fn load(specs: &[ModelSpec], wanted: &[String]) -> Result<Self, PolicyError> {
        let mut r = Registry::default();
        for s in specs {
            r.insert(&s.label, Policy::load(&s.weights)?);
        }
        // `rollout-<base>`, `lookahead-<base>`, `peek-<base>` and
        // `predict-<base>` are the evaluation harness's teacher rows: they
        // need their base, and a base that is itself a search needs its own.
        let wanted: Vec<&str> = wanted.iter().map(|w| aim_eval::innermost_base(w)).collect();
        for w in wanted {
            if !r.models.contains_key(w) && !aim_planners::CLASSICAL.contains(&w) {
                match shipped(w) {
                    Some(policy) => r.insert(w, policy?),
                    None => {
                        return Err(PolicyError::UnknownPlanner(format!(
                        "unknown planner {w:?}: not a classical planner ({}) and no model given \
                             (pass --model {w}=PATH.safetensors)",
                        aim_planners::CLASSICAL.join(", ")
                    )))
                    }
                }
            }
        }
        Ok(r)
    }

    fn insert(&mut self, label: &str, policy: Policy) {
        self.models.insert(label.to_owned(), Arc::new(policy));
    }
}

/// The classical planners and the registered learned ones.
impl PlannerFactory for Registry {
    fn names(&self) -> Vec<String> {
        let mut names = aim_planners::Classical.names();
        names.extend(self.models.keys().cloned());
        names
    }

    fn create(&self, name: &str, config: PlannerConfig) -> Result<Box<dyn Planner>, PlannerError> {
        match self.models.get(name) {
            Some(policy) => Ok(Box::new(AimPlanner::named(
                name,
                Arc::clone(policy),
                config,
            ))),
            None => aim_planners::classical(name, config),
        }
    }
}
