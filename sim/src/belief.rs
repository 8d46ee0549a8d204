//! What lies past the frontiers, as a planner may believe it: the band of
//! unknown space near known free space ([`imagined_band`]), the worlds the
//! rollout teacher continues an episode in ([`imagine`]: every band cell
//! free, the truth, or a prediction), and the [`OccupancyPredictor`] trait
//! a learned map predictor implements (`aim-policy` has one; this crate has
//! no networks).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use aim_mapping::{Cell, CellState, OccupancyGrid};

use crate::SimError;

/// Predicts the unknown part of a joint map from its known part.
pub trait OccupancyPredictor: Send + Sync + std::fmt::Debug {
    /// A short name for errors and reports.
    fn name(&self) -> &str;

    /// How far past known free space it predicts, metres (cells beyond get
    /// no prediction).
    fn horizon_m(&self) -> f64;

    /// The grid resolution it reads, metres; other grids are an error.
    fn resolution_m(&self) -> f64;

    /// One flag per cell of `joint`, in its index order: whether the cell is
    /// predicted free. Only unknown cells' flags are read; a predictor sees
    /// nothing but `joint`.
    fn predict_free(&self, joint: &OccupancyGrid) -> Result<Vec<bool>, SimError>;

    /// One probability per cell of `joint`, in its index order, that the
    /// cell is free: the belief behind [`OccupancyPredictor::predict_free`]
    /// before its threshold, which a search over several predicted worlds
    /// reads ([`world_thresholds`]). The default is `predict_free` read as
    /// certain (1 or 0).
    fn free_probability(&self, joint: &OccupancyGrid) -> Result<Vec<f32>, SimError> {
        Ok(self
            .predict_free(joint)?
            .into_iter()
            .map(|free| f32::from(u8::from(free)))
            .collect())
    }
}

/// A predictor that remembers its last map and answer, so two readers of
/// one decision (a `predict-` base search and the predicted gain of a
/// learned planner) pay for one pass. It answers as `inner` does: a
/// predictor sees nothing but the map, so the same map gets the same
/// answer.
#[derive(Debug)]
pub struct RememberLast {
    inner: Arc<dyn OccupancyPredictor>,
    last: Mutex<Option<(OccupancyGrid, Vec<bool>)>>,
}

impl RememberLast {
    pub fn new(inner: Arc<dyn OccupancyPredictor>) -> Self {
        Self {
            inner,
            last: Mutex::new(None),
        }
    }
}

impl OccupancyPredictor for RememberLast {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn horizon_m(&self) -> f64 {
        self.inner.horizon_m()
    }

    fn resolution_m(&self) -> f64 {
        self.inner.resolution_m()
    }

    fn predict_free(&self, joint: &OccupancyGrid) -> Result<Vec<bool>, SimError> {
        // The lock is not held while the inner predictor runs; a poisoned
        // lock only costs the memory.
        if let Ok(last) = self.last.lock() {
            if let Some((_, free)) = last.as_ref().filter(|(map, _)| map == joint) {
                return Ok(free.clone());
            }
        }
        let free = self.inner.predict_free(joint)?;
        if let Ok(mut last) = self.last.lock() {
            *last = Some((joint.clone(), free.clone()));
        }
        Ok(free)
    }

    /// Forwarded, not remembered: only the flags are shared between readers.
    fn free_probability(&self, joint: &OccupancyGrid) -> Result<Vec<f32>, SimError> {
        self.inner.free_probability(joint)
    }
}

/// Two beliefs joined at the band of `inner`: `inner`'s prediction where
/// it reaches, and past it, out to `beyond_m` further, either the
/// optimistic imagination (every unknown cell free, [`Self::optimistic`]) or
/// another predictor's answer ([`Self::with_outer`], e.g. one trained for a
/// wider band), so a search on the predicted world sees past the walls a
/// predicted world otherwise ends in. Its horizon is `inner`'s plus
/// `beyond_m`; a predicted world of that horizon is one pass.
#[derive(Debug)]
pub struct BeyondBand {
    inner: Arc<dyn OccupancyPredictor>,
    /// `None`: optimistic.
    outer: Option<Arc<dyn OccupancyPredictor>>,
    beyond_m: f64,
    name: String,
}

impl BeyondBand {
    /// Free past `inner`'s band; `beyond_m` must be positive and finite.
    pub fn optimistic(inner: Arc<dyn OccupancyPredictor>, beyond_m: f64) -> Result<Self, SimError> {
        Self::new(inner, None, beyond_m)
    }

    /// `outer`'s answer past `inner`'s band: `outer` must read `inner`'s
    /// grid and reach `beyond_m` past `inner`'s horizon.
    pub fn with_outer(
        inner: Arc<dyn OccupancyPredictor>,
        outer: Arc<dyn OccupancyPredictor>,
        beyond_m: f64,
    ) -> Result<Self, SimError> {
        if (outer.resolution_m() - inner.resolution_m()).abs() > 1e-9 {
            return Err(SimError::Prediction(format!(
                "{} reads a {} m grid, {} a {} m one",
                outer.name(),
                outer.resolution_m(),
                inner.name(),
                inner.resolution_m()
            )));
        }
        if outer.horizon_m() + 1e-9 < inner.horizon_m() + beyond_m {
            return Err(SimError::Prediction(format!(
                "{} predicts {} m past the frontiers, short of {} m + {beyond_m} m",
                outer.name(),
                outer.horizon_m(),
                inner.horizon_m()
            )));
        }
        Self::new(inner, Some(outer), beyond_m)
    }

    fn new(
        inner: Arc<dyn OccupancyPredictor>,
        outer: Option<Arc<dyn OccupancyPredictor>>,
        beyond_m: f64,
    ) -> Result<Self, SimError> {
        if !(beyond_m.is_finite() && beyond_m > 0.0) {
            return Err(SimError::Prediction(format!(
                "the band past a prediction must be positive, not {beyond_m} m"
            )));
        }
        let past = outer.as_ref().map_or("optimistic", |o| o.name());
        let name = format!("{}, then {beyond_m} m {past}", inner.name());
        Ok(Self {
            inner,
            outer,
            beyond_m,
            name,
        })
    }

    /// `inner`'s answer (`ask`: flags or probabilities, `what` for errors)
    /// with every unknown cell outside its band taken from the outer
    /// predictor's, or set to `free` without one.
    fn join<T: Copy>(
        &self,
        joint: &OccupancyGrid,
        what: &str,
        free: T,
        ask: impl Fn(&dyn OccupancyPredictor) -> Result<Vec<T>, SimError>,
    ) -> Result<Vec<T>, SimError> {
        let answer_of = |p: &dyn OccupancyPredictor| {
            let answer = ask(p)?;
            check_answer(p, what, answer.len(), joint)?;
            Ok::<_, SimError>(answer)
        };
        let mut answer = answer_of(&*self.inner)?;
        let past = self.outer.as_deref().map(answer_of).transpose()?;
        let depth = imagined_band(joint, self.inner.horizon_m());
        for (i, a) in answer.iter_mut().enumerate() {
            if depth[i] == u32::MAX && joint.cells()[i] == CellState::Unknown {
                *a = past.as_ref().map_or(free, |p| p[i]);
            }
        }
        Ok(answer)
    }
}

impl OccupancyPredictor for BeyondBand {
    fn name(&self) -> &str {
        &self.name
    }

    fn horizon_m(&self) -> f64 {
        self.inner.horizon_m() + self.beyond_m
    }

    fn resolution_m(&self) -> f64 {
        self.inner.resolution_m()
    }

    fn predict_free(&self, joint: &OccupancyGrid) -> Result<Vec<bool>, SimError> {
        self.join(joint, "flags", true, |p| p.predict_free(joint))
    }

    fn free_probability(&self, joint: &OccupancyGrid) -> Result<Vec<f32>, SimError> {
        self.join(joint, "probabilities", 1.0, |p| p.free_probability(joint))
    }
}

/// The thresholds of `worlds` predicted worlds: the midpoints `(j + 1/2) /
/// worlds` of equal strata of [0, 1]. A world keeps the cells whose free
/// probability is above its threshold, so the worlds are a stratified
/// sample of one uniform draw shared by every cell of a world: a cell is
/// free in a share of them equal to its probability (to `1 / worlds`), and
/// each world stays as coherent as one thresholded prediction (a doorway
/// opens together with the room behind it). One world is the usual 0.5.
pub fn world_thresholds(worlds: usize) -> Vec<f32> {
    (0..worlds)
        .map(|j| ((2 * j + 1) as f64 / (2 * worlds) as f64) as f32)
        .collect()
}

/// The 4-connected breadth-first depth, in cells, of every unknown cell
/// within `horizon_m` of a known free cell, spreading through unknown cells
/// only (`u32::MAX`: outside the band, or not unknown). Known free cells
/// have depth 0. The search does not read what the unknown cells are, so
/// this is the band every belief below is drawn in (the cells a map
/// predictor is trained and scored on).
pub fn imagined_band(joint: &OccupancyGrid, horizon_m: f64) -> Vec<u32> {
    band(joint, horizon_m, |_| true)
}

/// [`imagined_band`] spreading on only from the unknown cells `free`
/// accepts (the truth for the peeked world, a prediction for a predicted
/// one): a reached cell that `free` refuses has its depth but the spread
/// stops there. That world's band is the reached cells `free` accepts
/// (the rest of what is reached it takes as obstacles).
pub fn band_through(
    joint: &OccupancyGrid,
    horizon_m: f64,
    free: impl Fn(usize) -> bool,
) -> Vec<u32> {
    band(joint, horizon_m, free)
}

/// `joint` with the band within `horizon_m` of known free space as
/// `predictor` predicts it ([`imagine`] through the cells it calls free): the
/// world of [`crate::ExplorationEnv::predicted`] and
/// [`crate::ExplorationEnv::predicted_from`]. A horizon past the
/// predictor's own is predicted in passes ([`iterated`]). A bad horizon, a
/// failed prediction or one of the wrong size is an error.
pub(crate) fn predicted_belief(
    joint: &OccupancyGrid,
    horizon_m: f64,
    predictor: &dyn OccupancyPredictor,
) -> Result<OccupancyGrid, SimError> {
    crate::check_imagined_horizon(horizon_m)?;
    iterated(joint, horizon_m, predictor.horizon_m(), |known| {
        let free = predictor.predict_free(known)?;
        check_answer(predictor, "flags", free.len(), known)?;
        Ok(free)
    })
}

/// [`imagine`] out to `horizon_m` with a prediction that reaches only
/// `pass_m` past known free space: each pass but the last fixes its band
/// (the cells `predict` calls free become free, the rest of the band
/// obstacles, unknown space beyond stays unknown), and the next predicts
/// from that map as if it were known, until the last pass's band reaches
/// `horizon_m`. One pass when `horizon_m <= pass_m`.
pub(crate) fn iterated(
    joint: &OccupancyGrid,
    horizon_m: f64,
    pass_m: f64,
    mut predict: impl FnMut(&OccupancyGrid) -> Result<Vec<bool>, SimError>,
) -> Result<OccupancyGrid, SimError> {
    if !(pass_m.is_finite() && pass_m > 0.0) {
        return Err(SimError::Prediction(format!(
            "a predictor's horizon must be positive, not {pass_m} m"
        )));
    }
    let mut known = std::borrow::Cow::Borrowed(joint);
    let mut left_m = horizon_m;
    loop {
        let free = predict(&known)?;
        if left_m <= pass_m + 1e-9 {
            return Ok(imagine(&known, left_m, |i| free[i]));
        }
        known = std::borrow::Cow::Owned(fix_band(&known, pass_m, |i| free[i]));
        left_m -= pass_m;
    }
}

/// The band within `horizon_m` of known free space set by `free` (the cells
/// it calls free free, the rest of the band obstacles), the unknown cells
/// outside it left unknown: the known map one pass of an [`iterated`]
/// prediction hands the next, and [`imagine`] before it walls off the rest.
fn fix_band(joint: &OccupancyGrid, horizon_m: f64, free: impl Fn(usize) -> bool) -> OccupancyGrid {
    let depth = band(joint, horizon_m, &free);
    let mut known = joint.clone();
    for (i, (c, &d)) in known.cells_mut().iter_mut().zip(&depth).enumerate() {
        if *c == CellState::Unknown && d != u32::MAX {
            *c = if free(i) {
                CellState::Free
            } else {
                CellState::Occupied
            };
        }
    }
    known
}

/// A predictor's answer has one `what` per cell of `joint`.
fn check_answer(
    predictor: &dyn OccupancyPredictor,
    what: &str,
    len: usize,
    joint: &OccupancyGrid,
) -> Result<(), SimError> {
    if len == joint.cells().len() {
        return Ok(());
    }
    Err(SimError::Prediction(format!(
        "{} predicted {len} {what} for a joint map of {} cells",
        predictor.name(),
        joint.cells().len()
    )))
}

/// `joint` with the band as `worlds` predicted worlds ([`world_thresholds`]
/// over one [`OccupancyPredictor::free_probability`] pass). One world is
/// [`predicted_belief`] (the predictor's own threshold). Zero worlds, a bad
/// horizon, a failed prediction or one of the wrong size is an error.
pub(crate) fn predicted_beliefs(
    joint: &OccupancyGrid,
    horizon_m: f64,
    predictor: &dyn OccupancyPredictor,
    worlds: usize,
) -> Result<Vec<OccupancyGrid>, SimError> {
    match worlds {
        0 => return Err(SimError::Prediction("zero predicted worlds".into())),
        1 => return Ok(vec![predicted_belief(joint, horizon_m, predictor)?]),
        _ => {}
    }
    crate::check_imagined_horizon(horizon_m)?;
    let pass_m = predictor.horizon_m();
    if horizon_m > pass_m + 1e-9 {
        // Each world's later passes predict from its own earlier ones.
        return world_thresholds(worlds)
            .into_iter()
            .map(|t| {
                iterated(joint, horizon_m, pass_m, |known| {
                    let p = predictor.free_probability(known)?;
                    check_answer(predictor, "probabilities", p.len(), known)?;
                    Ok(p.into_iter().map(|p| p > t).collect())
                })
            })
            .collect();
    }
    let p = predictor.free_probability(joint)?;
    check_answer(predictor, "probabilities", p.len(), joint)?;
    Ok(world_thresholds(worlds)
        .into_iter()
        .map(|t| imagine(joint, horizon_m, |i| p[i] > t))
        .collect())
}

/// The joint map with the unknown cells within `horizon_m` of a known free
/// cell (breadth first through unknown cells, 4-connected) set by `free`:
/// the search spreads only through cells `free` says are free (so a
/// believed wall hides what is behind it), those cells become free, the
/// band cells it calls not free become obstacles, and every unknown cell
/// outside the band is an obstacle. `|_| true` is the optimistic imagined
/// world, the truth's free cells the peeked world.
pub(crate) fn imagine(
    joint: &OccupancyGrid,
    horizon_m: f64,
    free: impl Fn(usize) -> bool,
) -> OccupancyGrid {
    let mut belief = fix_band(joint, horizon_m, free);
    for c in belief.cells_mut() {
        if *c == CellState::Unknown {
            *c = CellState::Occupied;
        }
    }
    belief
}

/// Breadth first from every known free cell through unknown cells, at most
/// `horizon_m` deep, continuing only from cells `free` accepts; every
/// unknown cell it reaches gets its depth.
fn band(joint: &OccupancyGrid, horizon_m: f64, free: impl Fn(usize) -> bool) -> Vec<u32> {
    let g = *joint.geometry();
    let depth_cells = (horizon_m / g.resolution_m).round() as u32;
    let mut depth = vec![u32::MAX; g.len()];
    let mut queue = VecDeque::new();
    for (i, &c) in joint.cells().iter().enumerate() {
        if c == CellState::Free {
            depth[i] = 0;
            queue.push_back(i);
        }
    }
    while let Some(i) = queue.pop_front() {
        if depth[i] >= depth_cells {
            continue;
        }
        let c = g.cell_at_index(i);
        for (dx, dy) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            if let Some(n) = g.index(Cell::new(c.x + dx, c.y + dy)) {
                if depth[n] == u32::MAX && joint.cells()[n] == CellState::Unknown {
                    depth[n] = depth[i] + 1;
                    if free(n) {
                        queue.push_back(n);
                    }
                }
            }
        }
    }
    depth
}

#[cfg(test)]
mod tests {
    use super::*;
    use aim_mapping::{GridGeometry, WorldPoint};
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Predicts a cell free when its index plus its pass count is even (so
    /// every pass answers differently), and counts its passes.
    #[derive(Debug, Default)]
    struct Counting {
        passes: AtomicUsize,
    }

    impl OccupancyPredictor for Counting {
        fn name(&self) -> &str {
            "counting"
        }
        fn horizon_m(&self) -> f64 {
            3.0
        }
        fn resolution_m(&self) -> f64 {
            0.1
        }
        fn predict_free(&self, joint: &OccupancyGrid) -> Result<Vec<bool>, SimError> {
            let pass = self.passes.fetch_add(1, Ordering::SeqCst);
            Ok((0..joint.cells().len())
                .map(|i| (i + pass).is_multiple_of(2))
                .collect())
        }
    }

    /// The same map twice costs one pass and gets the first answer; another
    /// map gets a pass of its own.
    #[test]
    fn remember_last_answers_a_repeated_map_without_a_pass() {
        let inner = Arc::new(Counting::default());
        let remembered = RememberLast::new(Arc::clone(&inner) as Arc<dyn OccupancyPredictor>);
        let g = GridGeometry::new(4, 3, 0.1, WorldPoint::new(0.0, 0.0));
        let mut map = OccupancyGrid::unknown(g);
        let first = remembered.predict_free(&map).expect("first");
        assert_eq!(remembered.predict_free(&map).expect("again"), first);
        assert_eq!(inner.passes.load(Ordering::SeqCst), 1);
        map.set(aim_mapping::Cell::new(1, 1), CellState::Free);
        let other = remembered.predict_free(&map).expect("other map");
        assert_eq!(inner.passes.load(Ordering::SeqCst), 2);
        assert_ne!(other, first, "a fresh pass, not the remembered answer");
        assert_eq!(remembered.name(), "counting");
    }
}
