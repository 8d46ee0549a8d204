//! `aim predictor train`: the occupancy predictor, supervised on the
//! simulator's ground truth. Examples are collected once per run (seeded, so
//! a resumed run collects the same ones), then `epochs` passes of Adam on
//! the masked binary cross-entropy of the band cells, each window under a
//! random one of the square's 8 symmetries, with a cosine learning rate.
//! After every epoch: the validation windows' [`BandMetrics`], a checkpoint
//! (`predictor.safetensors` + `.json`), `curves.csv` and `curves.svg`/`.png`.
//! Inside an epoch, every `checkpoint_every` and when `stop` is set:
//! `checkpoint.safetensors` + `.json`, the weights so far with the
//! minibatches done ([`PartialEpoch`]). Beside either, `optimizer.bin`:
//! Adam's moments at that point. A resumed run continues from the later of
//! the two with those moments, skipping the minibatches done, and so takes
//! the steps of an unbroken run.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use aim_mapping::render::{LinePlot, Series};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::data::{DataConfig, Window};
use super::{BandMetrics, MapPredictor, PartialEpoch, PredictorConfig, PredictorMeta};
use crate::train::adam::{Adam, AdamState};
use crate::train::state::{read_tagged, write_tagged};
use crate::PolicyError;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PredictorTrainConfig {
    pub net: PredictorConfig,
    pub data: DataConfig,
    pub epochs: usize,
    /// Windows per minibatch.
    pub batch: usize,
    /// Cosine from `lr` to `final_lr` over all epochs.
    pub lr: f64,
    pub final_lr: f64,
    pub seed: u64,
    /// Start from this predictor's weights (`predictor.safetensors` of the
    /// same `widths`), not from random ones: a predictor of another band
    /// or window fine-tuned from one trained before. A relative path is
    /// read from the working directory.
    pub init: Option<PathBuf>,
}

impl Default for PredictorTrainConfig {
    fn default() -> Self {
        Self {
            net: PredictorConfig::default(),
            data: DataConfig::default(),
            epochs: 3,
            batch: 16,
            lr: 2e-3,
            final_lr: 1e-4,
            seed: 0,
            init: None,
        }
    }
}

impl PredictorTrainConfig {
    pub fn validate(&self) -> Result<(), PolicyError> {
        self.net.validate()?;
        self.data.validate()?;
        if self.epochs == 0 || self.batch == 0 {
            return Err(PolicyError::Train(
                "epochs and batch must be at least 1".into(),
            ));
        }
        let lr_ok = |lr: f64| lr.is_finite() && lr > 0.0;
        if !lr_ok(self.lr) || !lr_ok(self.final_lr) {
            return Err(PolicyError::Train(format!(
                "lr {} and final_lr {} must be positive",
                self.lr, self.final_lr
            )));
        }
        Ok(())
    }

    fn lr_at(&self, progress: f64) -> f64 {
        let c = 0.5 * (1.0 + (std::f64::consts::PI * progress.clamp(0.0, 1.0)).cos());
        self.final_lr + (self.lr - self.final_lr) * c
    }
}

pub struct TrainOptions {
    pub out: PathBuf,
    pub resume: bool,
    /// Recorded in the metadata.
    pub command: String,
    pub commit: String,
    /// How often a checkpoint is taken inside an epoch.
    pub checkpoint_every: Duration,
    /// Set (e.g. at SIGINT): checkpoint after the minibatch in flight and
    /// return, with [`PredictorMeta::partial`] saying where it stopped.
    pub stop: Arc<AtomicBool>,
}

impl TrainOptions {
    /// Into `out`, afresh or resumed; a checkpoint every 10 minutes, never
    /// stopped.
    pub fn new(out: PathBuf, resume: bool, command: String, commit: String) -> Self {
        Self {
            out,
            resume,
            command,
            commit,
            checkpoint_every: Duration::from_secs(600),
            stop: Arc::new(AtomicBool::new(false)),
        }
    }
}

/// What training reports as it goes.
#[derive(Debug, Clone)]
pub enum Progress {
    /// Collecting examples: episodes done of total.
    Collect {
        validation: bool,
        done: usize,
        total: usize,
    },
    /// Minibatches done of the epoch's total, with the running loss.
    Batch {
        epoch: usize,
        done: usize,
        total: usize,
        loss: f64,
    },
    /// A checkpoint inside `epoch` after `done` minibatches; `stopped`: the
    /// run was asked to stop and returns now.
    Checkpoint {
        epoch: usize,
        done: usize,
        stopped: bool,
    },
    Epoch(EpochReport),
}

#[derive(Debug, Clone, PartialEq)]
pub struct EpochReport {
    pub epoch: usize,
    pub epochs: usize,
    pub train_windows: usize,
    pub train_loss: f64,
    pub validation: BandMetrics,
    pub secs: f64,
}

pub fn weights_path(out: &Path) -> PathBuf {
    out.join("predictor.safetensors")
}

/// The checkpoint taken inside an epoch (removed when the epoch ends).
pub fn checkpoint_path(out: &Path) -> PathBuf {
    out.join("checkpoint.safetensors")
}

/// The optimiser's moments beside the weights of every checkpoint, so a
/// resumed run takes the steps of an unbroken one.
pub fn optimizer_path(out: &Path) -> PathBuf {
    out.join("optimizer.bin")
}

const OPTIMIZER_MAGIC: &[u8; 8] = b"AIMPRO01";

/// Where in a run a state was taken: epochs done, minibatches of the next.
type At = (usize, usize);

fn save_optimizer(out: &Path, at: At, opt: &Adam) -> Result<(), PolicyError> {
    write_tagged(&optimizer_path(out), OPTIMIZER_MAGIC, &(at, opt.state()?))
}

/// Restores the state taken at `at`; a missing one or one of another point
/// leaves the optimiser fresh, with a warning.
fn restore_optimizer(out: &Path, at: At, opt: &mut Adam) -> Result<(), PolicyError> {
    let path = optimizer_path(out);
    let saved = read_tagged::<(At, AdamState)>(&path, OPTIMIZER_MAGIC).ok();
    match saved {
        Some((when, state)) if when == at => Ok(opt.restore(&state)?),
        Some((when, _)) => {
            tracing::warn!(
                "{} was taken at epoch {} minibatch {}, the weights at epoch {} minibatch {}: Adam starts afresh",
                path.display(), when.0, when.1, at.0, at.1
            );
            Ok(())
        }
        None => {
            tracing::warn!(
                "{} is missing or unreadable (a checkpoint from before it was kept): Adam starts afresh",
                path.display()
            );
            Ok(())
        }
    }
}

/// The predictor to resume from: the checkpoint inside an epoch if it is
/// past the last finished epoch and inside the run's `epochs`, else that
/// epoch's weights, else none.
fn resume_from(out: &Path, epochs: usize) -> Result<Option<MapPredictor>, PolicyError> {
    let weights = weights_path(out);
    let finished = weights
        .exists()
        .then(|| MapPredictor::load(&weights))
        .transpose()?;
    let checkpoint = checkpoint_path(out);
    if checkpoint.exists() {
        let partial = MapPredictor::load(&checkpoint)?;
        let done = finished.as_ref().map_or(0, |p| p.meta.epochs_done);
        let inside = partial.meta.epochs_done >= done && partial.meta.epochs_done < epochs;
        if partial.meta.partial.is_some() && inside {
            return Ok(Some(partial));
        }
    }
    Ok(finished)
}

const CSV_HEADER: &str =
    "epoch,train_windows,train_loss,val_loss,val_accuracy,val_free_fraction,val_free_precision,val_free_recall,val_band_cells,secs,val_world_iou,val_world_cells_ratio";

fn csv_row(r: &EpochReport) -> String {
    let v = &r.validation;
    format!(
        "{},{},{:.5},{:.5},{:.5},{:.5},{:.5},{:.5},{},{:.1},{:.5},{:.5}",
        r.epoch,
        r.train_windows,
        r.train_loss,
        v.loss,
        v.accuracy,
        v.free_fraction,
        v.free_precision,
        v.free_recall,
        v.band_cells,
        r.secs,
        v.world_iou,
        v.world_cells_ratio
    )
}

fn read_csv(path: &Path, epochs: usize) -> Vec<String> {
    std::fs::read_to_string(path)
        .map(|t| t.lines().skip(1).take(epochs).map(str::to_owned).collect())
        .unwrap_or_default()
}

/// Masked binary cross-entropy with logits, summed over the band cells.
fn bce_sum(
    logits: &candle_core::Tensor,
    target: &[f32],
    mask: &[f32],
) -> Result<candle_core::Tensor, PolicyError> {
    let shape = logits.shape().clone();
    let dev = logits.device();
    let y = candle_core::Tensor::from_slice(target, &shape, dev)?;
    let m = candle_core::Tensor::from_slice(mask, &shape, dev)?;
    // max(x, 0) - x y + log(1 + exp(-|x|)): stable for every x.
    let soft = (logits.abs()?.neg()?.exp()? + 1.0)?.log()?;
    let l = ((logits.relu()? - (logits * &y)?)? + soft)?;
    Ok((l * m)?.sum_all()?)
}

/// The validation metrics of `windows` (no gradient, no symmetry).
pub fn evaluate(
    predictor: &MapPredictor,
    windows: &[Window],
    batch: usize,
) -> Result<BandMetrics, PolicyError> {
    let t = predictor.meta.net.threshold as f64;
    let (horizon_m, resolution_m) = (
        predictor.meta.net.horizon_m,
        predictor.meta.net.resolution_m,
    );
    let (mut cells, mut loss, mut right, mut free, mut said_free, mut both) =
        (0usize, 0.0f64, 0usize, 0usize, 0usize, 0usize);
    let (mut world_both, mut world_either, mut world_predicted, mut world_peeked) =
        (0usize, 0usize, 0usize, 0usize);
    for chunk in windows.chunks(batch.max(1)) {
        let items: Vec<_> = chunk.iter().map(|w| (w, 0u8)).collect();
        let (logits, target, mask) = predictor.batch(&items, false)?;
        loss += bce_sum(&logits, &target, &mask)?.to_scalar::<f32>()? as f64;
        let x = logits.flatten_all()?.to_vec1::<f32>()?;
        // Predicted free at the threshold, every cell of the chunk.
        let said: Vec<bool> = x
            .iter()
            .map(|&l| 1.0 / (1.0 + (-(l as f64)).exp()) > t)
            .collect();
        // Symmetry 0: the logits are in each window's own cell order.
        let mut offset = 0;
        for w in chunk {
            let n = w.width * w.height;
            let predicted = w.world_band(&said[offset..offset + n], horizon_m, resolution_m);
            offset += n;
            let peeked = w.peeked_band(horizon_m, resolution_m);
            for (&p, &q) in predicted.iter().zip(&peeked) {
                world_both += usize::from(p && q);
                world_either += usize::from(p || q);
                world_predicted += usize::from(p);
                world_peeked += usize::from(q);
            }
        }
        for ((&pf, &y), &m) in said.iter().zip(&target).zip(&mask) {
            if m == 0.0 {
                continue;
            }
            let tf = y > 0.5;
            cells += 1;
            right += usize::from(pf == tf);
            free += usize::from(tf);
            said_free += usize::from(pf);
            both += usize::from(pf && tf);
        }
    }
    let ratio = |a: usize, b: usize| if b == 0 { 0.0 } else { a as f64 / b as f64 };
    Ok(BandMetrics {
        band_cells: cells,
        loss: ratio(1, cells) * loss,
        accuracy: ratio(right, cells),
        free_fraction: ratio(free, cells),
        free_precision: ratio(both, said_free),
        free_recall: ratio(both, free),
        world_iou: ratio(world_both, world_either),
        world_cells_ratio: ratio(world_predicted, world_peeked),
    })
}

/// Trains per `cfg` into `opts.out`; `on_progress` sees collection, every
/// minibatch and every epoch. Returns the final predictor.
pub fn train(
    cfg: &PredictorTrainConfig,
    opts: &TrainOptions,
    on_progress: &mut (dyn FnMut(Progress) + Send),
) -> Result<MapPredictor, PolicyError> {
    cfg.validate()?;
    std::fs::create_dir_all(&opts.out)?;
    let weights = weights_path(&opts.out);
    let resumed = if opts.resume {
        resume_from(&opts.out, cfg.epochs)?
    } else {
        None
    };
    let mut predictor = match resumed {
        Some(p) => {
            if p.meta.net != cfg.net || p.meta.data != cfg.data {
                return Err(PolicyError::Train(format!(
                    "--resume: {} was trained with another [net] or [data] than this config",
                    opts.out.display()
                )));
            }
            p
        }
        None => {
            let mut meta = PredictorMeta::new(cfg.net.clone());
            meta.data = cfg.data.clone();
            match &cfg.init {
                None => MapPredictor::init(meta, cfg.seed)?,
                Some(from) => {
                    let mut p = MapPredictor::load(from)
                        .map_err(|e| PolicyError::Train(format!("init {}: {e}", from.display())))?;
                    if p.meta.net.widths != cfg.net.widths {
                        return Err(PolicyError::Train(format!(
                            "init {} has widths {:?}, the config {:?}",
                            from.display(),
                            p.meta.net.widths,
                            cfg.net.widths
                        )));
                    }
                    p.meta = meta;
                    p
                }
            }
        }
    };
    predictor.meta.training_command = opts.command.clone();
    predictor.meta.commit = opts.commit.clone();
    predictor.meta.train = serde_json::to_value(cfg)?;
    let start_epoch = predictor.meta.epochs_done;
    let mut partial = predictor.meta.partial.take();
    let csv = opts.out.join("curves.csv");
    let mut rows = read_csv(&csv, start_epoch);
    if start_epoch >= cfg.epochs {
        return Ok(predictor);
    }

    let horizon = cfg.net.horizon_m;
    // Collection runs episodes in parallel: progress goes through a lock.
    let (train_windows, val_windows) = {
        let progress = std::sync::Mutex::new(&mut *on_progress);
        let report = |validation: bool| {
            let progress = &progress;
            move |done: usize, total: usize| {
                if let Ok(mut p) = progress.lock() {
                    p(Progress::Collect {
                        validation,
                        done,
                        total,
                    });
                }
            }
        };
        (
            cfg.data.collect(horizon, false, &report(false))?,
            cfg.data.collect(horizon, true, &report(true))?,
        )
    };
    if train_windows.is_empty() || val_windows.is_empty() {
        return Err(PolicyError::Train(
            "the episodes gave no windows (no frontiers?)".into(),
        ));
    }

    let batches_per_epoch = train_windows.len().div_ceil(cfg.batch);
    let total_batches = batches_per_epoch * cfg.epochs;
    let mut opt = Adam::new(&predictor.varmap, cfg.lr)?;
    if opts.resume && (start_epoch > 0 || partial.is_some()) {
        let at = (start_epoch, partial.as_ref().map_or(0, |p| p.batches_done));
        restore_optimizer(&opts.out, at, &mut opt)?;
    }
    let checkpoint = checkpoint_path(&opts.out);
    let mut last_checkpoint = Instant::now();
    for epoch in start_epoch..cfg.epochs {
        let started = Instant::now();
        let mut rng =
            ChaCha8Rng::seed_from_u64(cfg.seed ^ (epoch as u64 + 1).wrapping_mul(0x9e37_79b9));
        let mut order: Vec<usize> = (0..train_windows.len()).collect();
        order.shuffle(&mut rng);
        // A checkpoint inside this epoch: go on where it stopped.
        let resumed = partial.take().unwrap_or(PartialEpoch {
            batches_done: 0,
            loss_sum: 0.0,
            cells_sum: 0.0,
            secs: 0.0,
        });
        let (mut loss_sum, mut cells_sum) = (resumed.loss_sum, resumed.cells_sum);
        for (b, chunk) in order.chunks(cfg.batch).enumerate() {
            // The symmetries are drawn for skipped minibatches too, so the
            // rest of the epoch sees what an unbroken one would.
            let symmetries: Vec<u8> = chunk.iter().map(|_| rng.random_range(0..8u8)).collect();
            if b < resumed.batches_done {
                continue;
            }
            let done = epoch * batches_per_epoch + b;
            opt.set_learning_rate(cfg.lr_at(done as f64 / total_batches as f64));
            let items: Vec<_> = chunk
                .iter()
                .zip(symmetries)
                .map(|(&i, s)| (&train_windows[i], s))
                .collect();
            let (logits, target, mask) = predictor.batch(&items, true)?;
            let cells: f32 = mask.iter().sum();
            if cells == 0.0 {
                continue;
            }
            let sum = bce_sum(&logits, &target, &mask)?;
            let loss = (sum / cells as f64)?;
            crate::train::update::step(&mut opt, &loss, 5.0)?;
            loss_sum += loss.to_scalar::<f32>()? as f64 * cells as f64;
            cells_sum += cells as f64;
            on_progress(Progress::Batch {
                epoch: epoch + 1,
                done: b + 1,
                total: batches_per_epoch,
                loss: loss_sum / cells_sum,
            });
            let stop = opts.stop.load(Ordering::Relaxed);
            if (stop || last_checkpoint.elapsed() >= opts.checkpoint_every)
                && b + 1 < batches_per_epoch
            {
                last_checkpoint = Instant::now();
                predictor.meta.partial = Some(PartialEpoch {
                    batches_done: b + 1,
                    loss_sum,
                    cells_sum,
                    secs: resumed.secs + started.elapsed().as_secs_f64(),
                });
                save_optimizer(&opts.out, (epoch, b + 1), &opt)?;
                predictor.save(&checkpoint)?;
                on_progress(Progress::Checkpoint {
                    epoch: epoch + 1,
                    done: b + 1,
                    stopped: stop,
                });
                if stop {
                    return Ok(predictor);
                }
                predictor.meta.partial = None;
            }
        }
        let validation = evaluate(&predictor, &val_windows, cfg.batch)?;
        let r = EpochReport {
            epoch: epoch + 1,
            epochs: cfg.epochs,
            train_windows: train_windows.len(),
            train_loss: loss_sum / cells_sum.max(1.0),
            validation: validation.clone(),
            secs: resumed.secs + started.elapsed().as_secs_f64(),
        };
        predictor.meta.epochs_done = epoch + 1;
        predictor.meta.validation = Some(validation);
        save_optimizer(&opts.out, (epoch + 1, 0), &opt)?;
        predictor.save(&weights)?;
        remove_checkpoint(&checkpoint)?;
        last_checkpoint = Instant::now();
        rows.push(csv_row(&r));
        std::fs::write(&csv, format!("{CSV_HEADER}\n{}\n", rows.join("\n")))?;
        write_plot(&opts.out.join("curves.png"), &rows)?;
        on_progress(Progress::Epoch(r));
    }
    Ok(predictor)
}

/// Removes the checkpoint inside an epoch and its metadata, if present.
fn remove_checkpoint(checkpoint: &Path) -> Result<(), PolicyError> {
    for f in [
        checkpoint.to_path_buf(),
        crate::checkpoint::meta_path(checkpoint),
    ] {
        match std::fs::remove_file(&f) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e.into()),
            _ => {}
        }
    }
    Ok(())
}

/// `curves.png` and `curves.svg`: train and validation loss, validation
/// accuracy and the all-free baseline's, per epoch.
fn write_plot(path: &Path, rows: &[String]) -> Result<(), PolicyError> {
    let cols: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            r.split(',')
                .map(|v| v.parse().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let series = |label: &str, col: usize, colour| Series {
        label: label.to_owned(),
        points: cols
            .iter()
            .filter(|c| c.len() > col && c[col].is_finite())
            .map(|c| (c[0], c[col]))
            .collect(),
        colour,
    };
    let plots = [
        series("train loss (nats)", 2, [30, 90, 200]),
        series("validation loss (nats)", 3, [200, 40, 40]),
        series("validation accuracy", 4, [30, 160, 60]),
        series("all-free accuracy", 5, [140, 140, 140]),
    ];
    let x_max = cols.len().max(1) as f64;
    let plot = LinePlot {
        title: "Occupancy predictor: band cells of the validation windows",
        x_label: "epoch",
        y_label: "loss (nats) / accuracy",
        series: &plots,
        x_max,
        y_max: 1.0,
    };
    plot.canvas(640, 360).save_png(path)?;
    std::fs::write(path.with_extension("svg"), plot.svg())?;
    Ok(())
}
