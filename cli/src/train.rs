//! `aim train`: trains the AIM policy (behaviour cloning, DAgger from the
//! rollout teacher, then PPO; a preset picks which).

use std::path::PathBuf;

use aim_policy::train::{Options, RoundReport, TrainConfig};
use clap::{Args, ValueEnum};

#[derive(Clone, Copy, ValueEnum)]
enum Preset {
    /// The first recipe: 64 x 64 raster, small and medium worlds, 45 cloning + 60 PPO rounds (under an hour on 2 CPU cores).
    Cpu,
    /// The paper's scale and hyper-parameters (Table I).
    Paper,
    /// The shipped recipe: the residual policy on CoScan, 40 DAgger rounds from the rollout teacher (half the decisions labelled, cosine learning rate), with the no-residual ablation and NCM trained alongside (about 90 minutes on 2 CPU cores).
    Teacher,
    /// The residual policy on the search predict-coscan (the shipped predictor), 10 DAgger rounds from the clairvoyant search rollout-coscan, with NCM and the no-residual ablation alongside (about 30 minutes on 2 CPU cores).
    Search,
    /// The residual policy on CoScan, 40 DAgger rounds from the search predict-coscan (it reads nothing privileged: the world the shipped predictor predicts), otherwise the teacher preset, with NCM and the no-residual ablation alongside (about an hour on 2 CPU cores).
    Distill,
    /// The distill preset with networks that know where the robots face (the heading on each robot node, the turn to set off added to each distance), with the network blind to it, NCM and the no-residual network alongside on the same labels (about an hour on 2 CPU cores).
    Heading,
}

#[derive(Args)]
pub struct TrainArgs {
    #[arg(long, value_enum, default_value = "teacher")]
    preset: Preset,
    /// A TOML file with a `TrainConfig` (replaces the preset; flags still apply).
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long, default_value = "aim-train")]
    out: PathBuf,
    /// Continue from `<out>/model.safetensors`, with the optimiser's moments and DAgger's labelled decisions of `<out>/trainer-state.bin`: the run goes on as if never stopped.
    #[arg(long)]
    resume: bool,
    /// Stop after this many rounds, with a checkpoint (`--resume` goes on from it): a long run in pieces.
    #[arg(long)]
    stop_after: Option<usize>,
    /// PPO rounds.
    #[arg(long)]
    rounds: Option<usize>,
    /// Behaviour-cloning rounds.
    #[arg(long)]
    bc_rounds: Option<usize>,
    /// DAgger rounds (the rollout teacher labels the policy's own states).
    #[arg(long)]
    dagger_rounds: Option<usize>,
    /// Ablation: the network alone, without the residual base planner.
    #[arg(long)]
    no_residual: bool,
    /// Episodes per round.
    #[arg(long)]
    episodes: Option<usize>,
    /// Training map sets (`aim eval --maps` syntax), comma-separated.
    #[arg(long, value_delimiter = ',')]
    maps: Vec<String>,
    /// The classical planner imitated in behaviour cloning.
    #[arg(long)]
    expert: Option<String>,
    /// Ablation: the critic sees F only, not F - F_hat.
    #[arg(long)]
    no_privileged: bool,
    /// Ablation: no MI estimator, coverage reward only.
    #[arg(long)]
    no_mi: bool,
    /// Train the NCM baseline (no map features in the actor).
    #[arg(long)]
    ncm: bool,
    #[arg(long)]
    seed: Option<u64>,
}

pub fn run(args: TrainArgs) -> anyhow::Result<()> {
    let mut cfg = match (&args.config, args.preset) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?
        }
        (None, Preset::Cpu) => TrainConfig::cpu(),
        (None, Preset::Paper) => TrainConfig::default(),
        (None, Preset::Teacher) => TrainConfig::teacher(),
        (None, Preset::Search) => TrainConfig::search(),
        (None, Preset::Distill) => TrainConfig::distill(),
        (None, Preset::Heading) => TrainConfig::heading(),
    };
    if let Some(r) = args.dagger_rounds {
        cfg.dagger_rounds = r;
    }
    if args.no_residual {
        cfg.net.residual_base = None;
        cfg.net.residual_predictor = None;
    }
    if let Some(r) = args.rounds {
        cfg.rounds = r;
    }
    if let Some(r) = args.bc_rounds {
        cfg.bc_rounds = r;
    }
    if let Some(e) = args.episodes {
        cfg.episodes_per_round = e;
    }
    if !args.maps.is_empty() {
        cfg.maps = args.maps.clone();
    }
    if let Some(e) = &args.expert {
        cfg.expert = e.clone();
    }
    if let Some(s) = args.seed {
        cfg.seed = s;
    }
    cfg.privileged &= !args.no_privileged;
    cfg.mi &= !args.no_mi;
    cfg.net.map_features &= !args.ncm;
    cfg.validate()?;
    std::fs::create_dir_all(&args.out)?;
    std::fs::write(args.out.join("train.toml"), toml::to_string(&cfg)?)?;

    let total = (cfg.bc_rounds + cfg.dagger_rounds + cfg.rounds) as u64;
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} train [{elapsed_precise}] {bar:30} {pos}/{len} rounds (eta {eta}) {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let opts = Options {
        out: args.out.clone(),
        resume: args.resume,
        stop_after: args.stop_after,
        command: std::env::args().collect::<Vec<_>>().join(" "),
        commit: crate::cli::commit(),
    };
    let mut on_round = |r: &RoundReport| {
        let line = if r.phase == "dagger" {
            format!(
                "{} {}/{}: coverage {:.3}, steps {:.0}, T95 {:.0}, {} labels, teacher gain {:.1} steps, loss {:.3}, entropy {:.3}, {:.1} s",
                r.phase, r.round, r.rounds, r.coverage, r.steps, r.t95, r.transitions,
                r.teacher_gain_steps, r.policy_loss, r.entropy, r.secs
            )
        } else {
            format!(
                "{} {}/{}: coverage {:.3}, steps {:.0}, return {:.2}, policy {:.3}, value {:.3}, entropy {:.3}, MI {:.3}, {:.1} s",
                r.phase, r.round, r.rounds, r.coverage, r.steps, r.episode_return, r.policy_loss,
                r.value_loss, r.entropy, r.mi_estimate, r.secs
            )
        };
        bar.inc(1);
        bar.set_message(format!(
            "{} {}: cov {:.3} steps {:.0}",
            r.phase, r.round, r.coverage, r.steps
        ));
        if !tty {
            eprintln!("train: {line}");
        }
    };
    let policy = aim_policy::train::train(&cfg, &opts, &mut on_round)?;
    bar.finish_and_clear();
    println!(
        "trained {} parameters ({} behaviour-cloning + {} DAgger + {} PPO rounds); wrote {}, curves.csv and curves.png to {}",
        policy.parameter_count(),
        policy.meta.bc_rounds_done,
        policy.meta.dagger_rounds_done,
        policy.meta.ppo_rounds_done,
        aim_policy::train::weights_path(&args.out).display(),
        args.out.display()
    );
    Ok(())
}
