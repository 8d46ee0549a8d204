//! `aim predictor train`: trains the occupancy predictor behind the
//! `predict-<base>` rows of `aim eval` (`aim_policy::predict`).

use std::path::PathBuf;

use aim_policy::predict::train::{PredictorTrainConfig, Progress, TrainOptions};
use clap::{Args, Subcommand};

#[derive(Subcommand)]
pub enum PredictorCommand {
    /// Train on windows of simulated exploration (resumable; curves.csv, curves.png).
    Train(TrainArgs),
    /// Score a predictor on validation windows: the per-cell metrics against
    /// its own target, and how far the world it predicts is the peeked one.
    Eval(EvalArgs),
}

#[derive(Args)]
pub struct EvalArgs {
    /// The predictor (`predictor.safetensors`; default: the shipped one).
    #[arg(long)]
    predictor: Option<PathBuf>,
    /// A `PredictorTrainConfig` TOML whose `[data]` gives the validation
    /// windows (default: the predictor's own `[data]`), so several
    /// predictors can be scored on the same windows.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Also write the metrics here as JSON.
    #[arg(long)]
    out: Option<PathBuf>,
}

#[derive(Args)]
pub struct TrainArgs {
    /// A TOML file with a `PredictorTrainConfig` (default: the built-in one; flags still apply).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, default_value = "aim-predictor")]
    out: PathBuf,
    /// Continue where `<out>` stopped: after its last finished epoch
    /// (`predictor.safetensors`), or inside the next one from its last
    /// checkpoint (`checkpoint.safetensors`).
    #[arg(long)]
    resume: bool,
    /// Minutes between checkpoints inside an epoch (SIGINT or SIGTERM also
    /// takes one, then stops).
    #[arg(long, default_value_t = 10.0)]
    checkpoint_minutes: f64,
    #[arg(long)]
    epochs: Option<usize>,
    /// Training episodes (examples are collected from them).
    #[arg(long)]
    episodes: Option<usize>,
}

pub fn run(which: PredictorCommand) -> anyhow::Result<()> {
    match which {
        PredictorCommand::Train(args) => train(args),
        PredictorCommand::Eval(args) => eval(args),
    }
}

fn eval(args: EvalArgs) -> anyhow::Result<()> {
    use aim_policy::predict::MapPredictor;
    let predictor = match &args.predictor {
        Some(p) => MapPredictor::load(p)?,
        None => MapPredictor::shipped()?,
    };
    let data = match &args.config {
        Some(path) => crate::services::read_config::<PredictorTrainConfig>(path)?.data,
        None => predictor.meta.data.clone(),
    };
    data.validate()?;
    eprintln!(
        "predictor eval: collecting {} validation episodes",
        data.validation_episodes
    );
    let windows = data.collect(predictor.meta.net.horizon_m, true, &|_, _| {})?;
    anyhow::ensure!(
        !windows.is_empty(),
        "the validation episodes gave no windows"
    );
    let m = aim_policy::predict::train::evaluate(&predictor, &windows, 16)?;
    let name = args
        .predictor
        .as_ref()
        .map_or("the shipped predictor".to_owned(), |p| {
            p.display().to_string()
        });
    println!(
        "{name} (target {:?}), {} windows, {} band cells: loss {:.4}, accuracy {:.4} (all in the target {:.4}), precision {:.3} recall {:.3}; predicted world vs peeked world: IoU {:.4}, cells {:.3}x",
        predictor.meta.data.target,
        windows.len(),
        m.band_cells,
        m.loss,
        m.accuracy,
        m.free_fraction,
        m.free_precision,
        m.free_recall,
        m.world_iou,
        m.world_cells_ratio
    );
    if let Some(out) = &args.out {
        std::fs::write(out, serde_json::to_string_pretty(&m)?)?;
    }
    Ok(())
}

fn train(args: TrainArgs) -> anyhow::Result<()> {
    let mut cfg: PredictorTrainConfig = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        None => PredictorTrainConfig::default(),
    };
    if let Some(e) = args.epochs {
        cfg.epochs = e;
    }
    if let Some(e) = args.episodes {
        cfg.data.episodes = e;
    }
    cfg.validate()?;
    std::fs::create_dir_all(&args.out)?;
    std::fs::write(args.out.join("train.toml"), toml::to_string(&cfg)?)?;
    if !(args.checkpoint_minutes.is_finite() && args.checkpoint_minutes > 0.0) {
        anyhow::bail!(
            "--checkpoint-minutes {} must be a positive number",
            args.checkpoint_minutes
        );
    }
    let mut opts = TrainOptions::new(
        args.out.clone(),
        args.resume,
        std::env::args().collect::<Vec<_>>().join(" "),
        crate::cli::commit(),
    );
    opts.checkpoint_every = std::time::Duration::from_secs_f64(args.checkpoint_minutes * 60.0);
    opts.stop = crate::services::stop_on_signal()?;
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} predictor [{elapsed_precise}] {bar:30} {pos}/{len} {msg} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let mut last_logged = std::time::Instant::now();
    let mut on_progress = |p: Progress| match p {
        Progress::Collect {
            validation,
            done,
            total,
        } => {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            let what = if validation { "validation" } else { "training" };
            bar.set_message(format!("{what} episodes"));
            if !tty && done == total {
                eprintln!("predictor: collected {total} {what} episodes");
            }
        }
        Progress::Batch {
            epoch,
            done,
            total,
            loss,
        } => {
            bar.set_length(total as u64);
            bar.set_position(done as u64);
            bar.set_message(format!("batches of epoch {epoch}, loss {loss:.4}"));
            if !tty && last_logged.elapsed().as_secs() >= 60 {
                last_logged = std::time::Instant::now();
                eprintln!("predictor: epoch {epoch} batch {done}/{total}, loss {loss:.4}");
            }
        }
        Progress::Checkpoint {
            epoch,
            done,
            stopped,
        } => {
            let line = format!(
                "checkpoint inside epoch {epoch} after {done} batches: {}",
                aim_policy::predict::train::checkpoint_path(&args.out).display()
            );
            if stopped {
                bar.println(format!("{line}; stopped, --resume goes on from it"));
            }
            if !tty {
                eprintln!("predictor: {line}");
            }
        }
        Progress::Epoch(r) => {
            let v = &r.validation;
            let line = format!(
                "epoch {}/{}: train loss {:.4}; validation loss {:.4}, accuracy {:.4} (all free {:.4}), free precision {:.3} recall {:.3}, {} band cells; {:.0} s",
                r.epoch, r.epochs, r.train_loss, v.loss, v.accuracy, v.free_fraction,
                v.free_precision, v.free_recall, v.band_cells, r.secs
            );
            bar.println(&line);
            if !tty {
                eprintln!("predictor: {line}");
            }
        }
    };
    let predictor = aim_policy::predict::train::train(&cfg, &opts, &mut on_progress)?;
    bar.finish_and_clear();
    if let Some(p) = &predictor.meta.partial {
        println!(
            "stopped inside epoch {} after {} batches; wrote {}; the same command with --resume goes on from there",
            predictor.meta.epochs_done + 1,
            p.batches_done,
            aim_policy::predict::train::checkpoint_path(&args.out).display()
        );
        return Ok(());
    }
    println!(
        "trained {} parameters ({} epochs); wrote {}, curves.csv and curves.png to {}",
        predictor.parameter_count(),
        predictor.meta.epochs_done,
        aim_policy::predict::train::weights_path(&args.out).display(),
        args.out.display()
    );
    Ok(())
}
