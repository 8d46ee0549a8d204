//! Which planners this build of `aim` can make: the classical ones always,
//! the learned ones (`aim`, `ncm`, `--model LABEL=PATH`) with the `learned`
//! cargo feature. `aim eval`, `aim planner` and `aim demo` get their factory
//! here, so a classical-only build refuses a learned planner with one clear
//! message.

use aim_planners::PlannerFactory;

/// A `--model LABEL=PATH.safetensors` argument.
#[cfg(feature = "learned")]
pub type ModelArg = aim_policy::ModelSpec;
/// A `--model` argument; a build without the learned planners refuses it.
#[cfg(not(feature = "learned"))]
pub type ModelArg = String;

/// The planners `aim eval` lists when none are asked for.
pub fn default_names() -> Vec<String> {
    let classical = aim_planners::CLASSICAL.iter().copied();
    #[cfg(feature = "learned")]
    let names = classical.chain(aim_policy::registry::shipped_names());
    #[cfg(not(feature = "learned"))]
    let names = classical;
    names.map(str::to_owned).collect()
}

/// The factory for `wanted`, with the learned planners of `models` (and the
/// shipped `aim` / `ncm` when wanted).
#[cfg(feature = "learned")]
pub fn factory(models: &[ModelArg], wanted: &[String]) -> anyhow::Result<Box<dyn PlannerFactory>> {
    Ok(Box::new(aim_policy::Registry::load(models, wanted)?))
}

/// The factory for `wanted`: classical planners only in this build.
#[cfg(not(feature = "learned"))]
pub fn factory(models: &[ModelArg], wanted: &[String]) -> anyhow::Result<Box<dyn PlannerFactory>> {
    let classical = |name: &str| {
        aim_planners::CLASSICAL.contains(&name)
            || aim_planners::CLASSICAL.contains(&aim_eval::innermost_base(name))
    };
    if let Some(m) = models.first() {
        anyhow::bail!("--model {m}: {}", not_built());
    }
    if let Some(w) = wanted.iter().find(|w| !classical(w)) {
        anyhow::bail!(
            "planner {w:?} is not a classical planner ({}), and {}",
            aim_planners::CLASSICAL.join(", "),
            not_built()
        );
    }
    Ok(Box::new(aim_planners::Classical))
}

/// The occupancy predictor at `path` (`aim eval --predictor`), or the one
/// shipped in the binary when none is named, with `threshold` in place of
/// its own when given.
#[cfg(feature = "learned")]
pub fn predictor(
    path: Option<&std::path::Path>,
    threshold: Option<f32>,
) -> anyhow::Result<Option<std::sync::Arc<dyn aim_sim::OccupancyPredictor>>> {
    let mut p = match path {
        Some(path) => aim_policy::predict::MapPredictor::load(path)
            .map_err(|e| anyhow::anyhow!("predictor {}: {e}", path.display()))?,
        None => aim_policy::predict::MapPredictor::shipped()?,
    };
    if let Some(t) = threshold {
        p.meta.net.threshold = t;
        p.meta.net.validate()?;
    }
    Ok(Some(std::sync::Arc::new(p)))
}

/// `aim eval --predictor`: refused in a build without the learned planners.
#[cfg(not(feature = "learned"))]
pub fn predictor(
    path: Option<&std::path::Path>,
    _threshold: Option<f32>,
) -> anyhow::Result<Option<std::sync::Arc<dyn aim_sim::OccupancyPredictor>>> {
    match path {
        None => Ok(None),
        Some(p) => anyhow::bail!("--predictor {}: {}", p.display(), not_built()),
    }
}

/// The factory of a planner service: its planner (learned from `model`
/// when that is set), and the searches on classical bases
/// (`lookahead-<planner>`, and `predict-<planner>` with `predictor`) rolling
/// out with the service's frontier analysis and supervisor (and the
/// in-process environment's sensor and horizon: the service does not know
/// the robots'), so an operator can switch to one (`SetPlanner`).
pub fn for_service(cfg: &aim_server::ServiceConfig) -> anyhow::Result<Box<dyn PlannerFactory>> {
    let path = (!cfg.predictor.is_empty()).then(|| std::path::Path::new(&cfg.predictor));
    let predictor = predictor(path, None)?;
    let search_base = aim_eval::deployable(&cfg.planner)
        .map_err(|e| anyhow::anyhow!("[planner] planner: {e}"))?
        .map(|(_, base)| base);
    if let Some(base) = search_base {
        if !cfg.model.is_empty() {
            anyhow::bail!(
                "[planner] model is set, but {:?} is a search on the classical planner {base:?}",
                cfg.planner
            );
        }
    }
    let wanted = [search_base.unwrap_or(&cfg.planner).to_owned()];
    let inner = if cfg.model.is_empty() || search_base.is_some() {
        factory(&[], &wanted)?
    } else {
        #[cfg(feature = "learned")]
        let model = aim_policy::ModelSpec {
            label: cfg.planner.clone(),
            weights: cfg.model.clone().into(),
        };
        #[cfg(not(feature = "learned"))]
        let model = cfg.model.clone();
        factory(&[model], &wanted)?
    };
    // A search's rollouts see with the range the classical planners assume
    // the robots' sensors have.
    let env = aim_sim::EnvConfig {
        analysis: cfg.analysis,
        supervisor: cfg.supervisor,
        sensor: aim_sim::SensorConfig {
            range_m: cfg.classical.sensor_range_m,
            ..aim_sim::SensorConfig::default()
        },
        ..aim_sim::EnvConfig::default()
    };
    let has_predictor = predictor.is_some();
    let factory =
        aim_eval::WithSearch::new(inner, env, predictor).with_teacher(aim_eval::TeacherOverrides {
            rollout_steps: cfg.rollout_steps,
            ..aim_eval::TeacherOverrides::default()
        });
    // A predictor the searches cannot use (another grid, a shorter
    // horizon) is a config error now, not at an operator's SetPlanner.
    if has_predictor {
        let probe = format!("{}coscan", aim_eval::PREDICT_PREFIX);
        factory
            .create(&probe, cfg.classical)
            .map_err(|e| anyhow::anyhow!("[planner] predictor {}: {e}", cfg.predictor))?;
    }
    Ok(Box::new(factory))
}

#[cfg(not(feature = "learned"))]
fn not_built() -> &'static str {
    "this aim was built without the learned planners: rebuild with the cargo feature `learned` (on by default)"
}
