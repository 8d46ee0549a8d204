use std::path::PathBuf;

use anyhow::Context;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Latency and throughput of every transport, two processes, vs memcpy.
    Transport {
        /// Comma-separated backends (zenoh, zenoh-shm, iceoryx2).
        #[arg(long, default_value = "zenoh,zenoh-shm,iceoryx2")]
        transports: String,
        /// Paced messages measured for latency per case.
        #[arg(long, default_value_t = 2000)]
        samples: u64,
        /// Seconds of back-to-back publishing for throughput per case.
        #[arg(long, default_value_t = 2.0)]
        burst_secs: f64,
    },
    /// FMM vs scikit-fmm, scan integration, the per-decision analysis and simulation throughput.
    Mapping {
        /// Where the scikit-fmm venv and scratch files go.
        #[arg(long, default_value = "target")]
        work_dir: PathBuf,
    },
    /// One occupancy-predictor training step with each convolution path (candle's, gemm, im2col).
    #[cfg(feature = "learned")]
    Predictor {
        /// Timed steps per path.
        #[arg(long, default_value_t = 10)]
        steps: usize,
        /// Windows per minibatch.
        #[arg(long, default_value_t = 16)]
        batch: usize,
        /// Window side, cells (a multiple of 8).
        #[arg(long, default_value_t = 64)]
        side: usize,
    },
    /// Learned-planner decision latency on a 480 x 480 map; SCNet in candle vs PyTorch.
    #[cfg(feature = "learned")]
    Policy {
        /// Where the PyTorch venv goes.
        #[arg(long, default_value = "target")]
        work_dir: PathBuf,
        /// Timed decisions per case.
        #[arg(long, default_value_t = 100)]
        decisions: usize,
        /// Timed SCNet forwards per case.
        #[arg(long, default_value_t = 30)]
        forwards: usize,
        /// Weights to measure besides the paper-scale network (default: the shipped aim model).
        #[arg(long)]
        model: Option<PathBuf>,
    },
    /// Fuzzing: every wire decoder and config parser on structured, mutated and random inputs; counts panics.
    Fuzz {
        /// Inputs per wire decoder.
        #[arg(long, default_value_t = 10_000_000)]
        inputs: u64,
        /// Inputs per config parser.
        #[arg(long, default_value_t = 200_000)]
        config_inputs: u64,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// N simulated agents, split over `aim sim` processes, against one `aim planner`, per transport.
    Fleet(crate::fleet::FleetArgs),
    /// Missions in a loop against one planner, the sim and the planner killed and restarted on a schedule; samples RSS, threads and open files of both.
    Soak(crate::soak::SoakArgs),
    /// The subscriber process of `bench transport` (started by it).
    #[command(hide = true)]
    TransportPeer {
        #[arg(long)]
        config: PathBuf,
        #[arg(long)]
        key: String,
        #[arg(long, default_value = "raw")]
        codec: String,
        #[arg(long, default_value_t = 64)]
        payload: usize,
        /// The iceoryx2 floor: iceoryx2's API alone.
        #[arg(long)]
        iceoryx2_floor: bool,
    },
}

pub fn run(which: BenchCommand) -> anyhow::Result<()> {
    match which {
        BenchCommand::Transport {
            transports,
            samples,
            burst_secs,
        } => {
            let kinds = transports
                .split(',')
                .map(|s| s.trim().parse().map_err(anyhow::Error::msg))
                .collect::<anyhow::Result<Vec<_>>>()?;
            let options = aim_transport::bench::BenchOptions {
                kinds,
                latency_samples: samples,
                throughput_secs: burst_secs,
                codecs: vec!["map".into()],
                ..Default::default()
            };
            let exe = std::env::current_exe().context("locating the aim binary")?;
            eprintln!(
                "bench transport: {} cases, two processes each ...",
                options.kinds.len() * options.payloads.len()
            );
            let rows = aim_transport::bench::run(&exe, &options, &codec)?;
            print!("{}", aim_transport::bench::markdown_table(&rows));
            Ok(())
        }
        BenchCommand::Mapping { work_dir } => {
            std::fs::create_dir_all(&work_dir)
                .with_context(|| format!("creating {}", work_dir.display()))?;
            let report =
                aim_sim::bench::run(&work_dir, &mut |step| eprintln!("bench mapping: {step}"))
                    .map_err(anyhow::Error::msg)?;
            print!("{}", aim_sim::bench::markdown(&report));
            Ok(())
        }
        #[cfg(feature = "learned")]
        BenchCommand::Policy {
            work_dir,
            decisions,
            forwards,
            model,
        } => {
            std::fs::create_dir_all(&work_dir)
                .with_context(|| format!("creating {}", work_dir.display()))?;
            let policy = match model {
                Some(path) => aim_policy::Policy::load(&path)?,
                None => aim_policy::registry::shipped("aim").context("no shipped aim model")??,
            };
            let model = Some(std::sync::Arc::new(policy));
            let opts = aim_policy::bench::BenchOptions {
                work_dir,
                decisions,
                forwards,
                model,
            };
            let r = aim_policy::bench::run(&opts, &|s| eprintln!("bench policy: {s}"))?;
            print!("{}", aim_policy::bench::markdown(&r));
            Ok(())
        }
        #[cfg(feature = "learned")]
        BenchCommand::Predictor { steps, batch, side } => {
            let opts = aim_policy::predict::bench::PredictorBenchOptions {
                widths: aim_policy::predict::PredictorConfig::default().widths,
                batch,
                side,
                steps,
            };
            let rows =
                aim_policy::predict::bench::run(&opts, &|s| eprintln!("bench predictor: {s}"))?;
            print!("{}", aim_policy::predict::bench::markdown(&opts, &rows));
            Ok(())
        }
        BenchCommand::Fleet(args) => crate::fleet::run(args),
        BenchCommand::Soak(args) => crate::soak::run(args),
        BenchCommand::Fuzz {
            inputs,
            config_inputs,
            seed,
        } => {
            let rows = crate::fuzz::run_all(seed, inputs, config_inputs);
            print!("{}", crate::fuzz::markdown(&rows));
            let panics: u64 = rows.iter().map(|(r, _)| r.panics).sum();
            for (r, _) in rows.iter().filter(|(r, _)| r.panics > 0) {
                eprintln!("{}: first panicking input {:?}", r.target, r.first_panic);
            }
            if panics > 0 {
                anyhow::bail!("{panics} inputs panicked");
            }
            Ok(())
        }
        BenchCommand::TransportPeer {
            config,
            key,
            codec: name,
            payload,
            iceoryx2_floor,
        } => {
            let text = std::fs::read_to_string(&config)
                .with_context(|| format!("reading {}", config.display()))?;
            let cfg: aim_transport::TransportConfig = toml::from_str(&text)?;
            if iceoryx2_floor {
                aim_transport::bench::run_floor_peer(&cfg, &key)?;
            } else {
                aim_transport::bench::run_peer(&cfg, &key, codec(&name, payload)?)?;
            }
            Ok(())
        }
    }
}

/// The codecs of `aim bench transport`: the transport's `raw` and the
/// project's map path, `map`.
fn codec(
    name: &str,
    payload: usize,
) -> Result<Box<dyn aim_transport::bench::BenchCodec>, aim_transport::TransportError> {
    match name {
        "map" => Ok(Box::new(MapPathCodec::new(payload))),
        other => aim_transport::bench::raw_codec(other, payload),
    }
}

/// The project's map path: an agent's `MapUpdate` of a full frame, its cells
/// encoded from a map patch straight into the transport's buffer (as the
/// agents and the planner write theirs); the receiver decodes and validates it into cells (as
/// the planner does with every update). One byte per cell (`ROS_I8`, not the
/// agents' run-length default) so a square patch of about `payload` cells
/// makes a message of about `payload` bytes. The phase rides in `seq`.
struct MapPathCodec {
    robot: aim_proto::RobotId,
    geometry: aim_mapping::GridGeometry,
    patch: aim_mapping::MapPatch,
    limits: aim_proto::WireLimits,
}

impl MapPathCodec {
    fn new(payload: usize) -> Self {
        use aim_mapping::{CellRegion, CellState};
        let side = ((payload as f64).sqrt() as u32).max(1);
        let geometry =
            aim_mapping::GridGeometry::new(side, side, 0.05, aim_mapping::WorldPoint::default());
        let cells = (0..geometry.len())
            .map(|i| match (i * 7919) % 10 {
                0..=5 => CellState::Free,
                6 => CellState::Occupied,
                _ => CellState::Unknown,
            })
            .collect();
        Self {
            robot: aim_proto::RobotId::new("robot0".to_owned()).expect("a valid robot id"),
            geometry,
            patch: aim_mapping::MapPatch {
                region: CellRegion::new(0, 0, side, side),
                cells,
            },
            limits: aim_proto::WireLimits::default(),
        }
    }
}

impl aim_transport::bench::BenchCodec for MapPathCodec {
    fn put(
        &self,
        publisher: &dyn aim_transport::Publisher,
        phase: u8,
        stamp_ns: u64,
    ) -> Result<(), aim_transport::TransportError> {
        let msg = aim_proto::encode::map_update_message(
            &self.robot,
            aim_proto::encode::MapUpdateParts {
                seq: u64::from(phase),
                stamp_ns,
                geometry: &self.geometry,
                patch: &self.patch,
                full_frame: true,
                encoding: aim_proto::pb::CellEncoding::RosI8,
            },
        );
        publisher.put_with(msg.encoded_len(), &mut |buf| msg.encode_raw(buf))
    }

    fn latency_gap(&self) -> std::time::Duration {
        // Building and decoding a full frame takes far longer than a raw copy.
        std::time::Duration::from_millis(3)
    }

    fn read(&self, payload: &[u8]) -> Option<(u8, u64, usize)> {
        let delta = aim_proto::validate::map_update(payload, &self.limits).ok()?;
        Some((delta.seq as u8, delta.stamp_ns, payload.len()))
    }
}
