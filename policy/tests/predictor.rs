//! The occupancy predictor: its windows and their symmetries, prediction on
//! a whole joint map, checkpoints, and a short training run that learns and
//! resumes.

use std::sync::Arc;

use aim_mapping::generator::SizeClass;
use aim_mapping::{CellState, GridGeometry, OccupancyGrid, WorldPoint};
use aim_policy::predict::data::{BandTarget, DataConfig, Truth, Window};
use aim_policy::predict::train::{evaluate, train, PredictorTrainConfig, TrainOptions};
use aim_policy::predict::{MapPredictor, PredictorConfig, PredictorMeta};
use aim_sim::{imagined_band, EnvConfig, ExplorationEnv, OccupancyPredictor, World};

fn tiny() -> PredictorTrainConfig {
    PredictorTrainConfig {
        net: PredictorConfig {
            widths: [4, 8, 8, 8],
            ..PredictorConfig::default()
        },
        data: DataConfig {
            maps: vec!["procedural:small:3".into()],
            validation_maps: vec!["procedural:small:2".into()],
            episodes: 3,
            validation_episodes: 2,
            planners: vec!["coscan".into()],
            max_steps: 300,
            side_cells: 32,
            ..DataConfig::default()
        },
        epochs: 2,
        batch: 8,
        ..PredictorTrainConfig::default()
    }
}

/// Training into `dir`, as a test names it.
fn options(dir: &std::path::Path, resume: bool) -> TrainOptions {
    TrainOptions::new(dir.to_path_buf(), resume, "test".into(), "test".into())
}

/// A joint map part-way into an episode, with its world.
fn explored() -> (Arc<World>, OccupancyGrid) {
    let world = Arc::new(World::procedural(SizeClass::Small, 4).expect("world"));
    let mut env =
        ExplorationEnv::reset_sampled(Arc::clone(&world), 3, 5, EnvConfig::default()).expect("env");
    let mut planner =
        aim_planners::classical("coscan", aim_planners::PlannerConfig::default()).expect("coscan");
    for _ in 0..4 {
        let goals: Vec<_> = planner
            .decide(&env.view(false))
            .iter()
            .map(|g| g.target)
            .collect();
        env.step(&goals).expect("step");
    }
    let joint = env.view(false).joint.clone();
    (world, joint)
}

#[test]
fn the_eight_symmetries_permute_a_window() {
    let (world, joint) = explored();
    let depth = imagined_band(&joint, 3.0);
    let g = joint.geometry();
    let centre = (0..depth.len())
        .find(|&i| depth[i] == 1)
        .expect("a frontier cell");
    let c = g.cell_at_index(centre);
    let peeked = Truth::peeked_depth(&joint, &world.truth, 3.0);
    let truth = Truth {
        grid: &world.truth,
        peeked_depth: &peeked,
    };
    let w = Window::cut(&joint, &depth, Some(truth), (c.x - 16, c.y - 16), (32, 32));
    assert!(w.in_band(16, 16), "the centre is a frontier cell");
    let (band, free) = w.band_counts();
    assert!(
        band > 0 && free > 0 && free < band,
        "band {band}, free {free}"
    );
    let planes = |s: u8| {
        let (mut i, mut t, mut m) = (Vec::new(), Vec::new(), Vec::new());
        w.planes(s, BandTarget::Free, &mut i, &mut t, &mut m);
        (i, t, m)
    };
    let (i0, t0, m0) = planes(0);
    assert_eq!(i0.len(), 4 * 32 * 32);
    // Where cell (x, y) goes: transposed, mirrored in x, mirrored in y.
    let (i1, t1, _) = planes(1);
    let (i2, t2, _) = planes(2);
    let (i4, t4, _) = planes(4);
    for y in 0..32 {
        for x in 0..32 {
            let k = y * 32 + x;
            for c in 0..4 {
                let o = c * 1024;
                assert_eq!(i1[o + x * 32 + y], i0[o + k], "transpose ({x}, {y})");
                assert_eq!(i2[o + y * 32 + (31 - x)], i0[o + k], "mirror x ({x}, {y})");
                assert_eq!(i4[o + (31 - y) * 32 + x], i0[o + k], "mirror y ({x}, {y})");
            }
            assert_eq!(t1[x * 32 + y], t0[k]);
            assert_eq!(t2[y * 32 + (31 - x)], t0[k]);
            assert_eq!(t4[(31 - y) * 32 + x], t0[k]);
        }
    }
    // One state plane per cell; the band plane is the mask.
    for k in 0..32 * 32 {
        assert_eq!(i0[k] + i0[1024 + k] + i0[2048 + k], 1.0);
        assert_eq!(i0[3072 + k], m0[k]);
    }
    let sorted = |v: &[f32]| {
        let mut v = v.to_vec();
        v.sort_by(f32::total_cmp);
        v
    };
    let mut seen = Vec::new();
    for s in 0..8 {
        let (i, t, m) = planes(s);
        assert_eq!(sorted(&t), sorted(&t0));
        assert_eq!(sorted(&m), sorted(&m0));
        assert_eq!(i.iter().sum::<f32>(), i0.iter().sum::<f32>());
        seen.push(i);
    }
    seen.sort_by(|a, b| {
        a.iter()
            .zip(b)
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    seen.dedup();
    assert_eq!(
        seen.len(),
        8,
        "an irregular window looks different under each symmetry"
    );
}

#[test]
fn a_prediction_covers_the_band_and_survives_a_checkpoint() {
    let (_world, joint) = explored();
    let p = MapPredictor::init(PredictorMeta::new(tiny().net), 3).expect("init");
    let prob = p.free_probability(&joint).expect("predict");
    assert_eq!(prob.len(), joint.cells().len());
    let depth = imagined_band(&joint, p.meta.net.horizon_m);
    let mut band = 0;
    for (i, &q) in prob.iter().enumerate() {
        if depth[i] != u32::MAX && joint.cells()[i] == CellState::Unknown {
            band += 1;
            assert!(q > 0.0 && q < 1.0, "cell {i}: {q}");
        } else {
            assert_eq!(q, 0.0, "cell {i} is not in the band");
        }
    }
    assert!(band > 1000, "{band} band cells");
    let free = p.predict_free(&joint).expect("flags");
    let t = p.meta.net.threshold;
    assert!(free.iter().zip(&prob).all(|(&f, &q)| f == (q > t)));

    let dir = tempfile::tempdir().expect("tempdir");
    let path = dir.path().join("p.safetensors");
    p.save(&path).expect("save");
    let q = MapPredictor::load(&path).expect("load");
    assert_eq!(q.meta, p.meta);
    assert_eq!(q.free_probability(&joint).expect("predict"), prob);

    // Another grid resolution is refused with a clear error.
    let g = GridGeometry::new(64, 64, 0.05, WorldPoint::new(0.0, 0.0));
    let e = p
        .free_probability(&OccupancyGrid::unknown(g))
        .expect_err("0.05 m");
    assert!(e.to_string().contains("0.05 m"), "{e}");
    // A map with nothing known has no band.
    let g = GridGeometry::new(64, 64, 0.1, WorldPoint::new(0.0, 0.0));
    assert!(p
        .free_probability(&OccupancyGrid::unknown(g))
        .expect("empty")
        .iter()
        .all(|&q| q == 0.0));
}

#[test]
fn the_shipped_predictor_is_the_one_in_benchmarks() {
    let shipped = MapPredictor::shipped().expect("the shipped predictor");
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../benchmarks/predictor/predictor.safetensors"
    );
    let file = MapPredictor::load(std::path::Path::new(path)).expect("benchmarks/predictor");
    assert_eq!(shipped.meta, file.meta);
    let (_world, joint) = explored();
    let p = shipped.free_probability(&joint).expect("predict");
    assert!(p.iter().any(|&q| q > 0.0), "the band is predicted");
    assert_eq!(p, file.free_probability(&joint).expect("predict"));
}

/// The peeked target is the part of the free target the truth's spread
/// reaches; a window's world under the truth is the peek seen inside it.
#[test]
fn the_peeked_target_is_the_truly_free_band_the_spread_reaches() {
    let (world, joint) = explored();
    let depth = imagined_band(&joint, 3.0);
    let peeked = Truth::peeked_depth(&joint, &world.truth, 3.0);
    let truth = Truth {
        grid: &world.truth,
        peeked_depth: &peeked,
    };
    let g = joint.geometry();
    let (mut free_cells, mut peeked_cells, mut walled_off) = (0, 0, 0);
    for centre in (0..depth.len())
        .filter(|&i| depth[i] == 1)
        .step_by(7)
        .take(12)
    {
        let c = g.cell_at_index(centre);
        let w = Window::cut(&joint, &depth, Some(truth), (c.x - 16, c.y - 16), (32, 32));
        let target = |t: BandTarget| {
            let (mut i, mut y, mut m) = (Vec::new(), Vec::new(), Vec::new());
            w.planes(0, t, &mut i, &mut y, &mut m);
            (y, m)
        };
        let (free, mask) = target(BandTarget::Free);
        let (peek, mask_peek) = target(BandTarget::Peeked);
        assert_eq!(mask, mask_peek, "one band for both targets");
        for k in 0..free.len() {
            assert!(peek[k] <= free[k], "a peeked cell is truly free");
            assert!(peek[k] <= mask[k], "peeked cells are band cells");
        }
        free_cells += (0..free.len()).filter(|&k| free[k] * mask[k] > 0.0).count();
        peeked_cells += peek.iter().filter(|&&v| v > 0.0).count();
        // Inside the window the truth's spread finds a part of the peek
        // (a path through cells outside it is not seen).
        let local = w.peeked_band(3.0, 0.1);
        for k in 0..local.len() {
            assert!(
                !local[k] || peek[k] > 0.0,
                "cell {k}: locally peeked, not peeked"
            );
        }
        // Calling everything free spreads through the whole band reached;
        // calling nothing free adds nothing.
        let all = w.world_band(&vec![true; local.len()], 3.0, 0.1);
        let none = w.world_band(&vec![false; local.len()], 3.0, 0.1);
        for k in 0..local.len() {
            assert!(!local[k] || all[k]);
            assert!(!all[k] || mask[k] > 0.0);
            assert!(!none[k]);
            walled_off += usize::from(free[k] * mask[k] > 0.0 && peek[k] == 0.0);
        }
    }
    assert!(peeked_cells > 0 && peeked_cells <= free_cells);
    assert!(
        walled_off > 0,
        "some truly free band cells are behind walls"
    );
}

#[test]
fn a_short_run_learns_and_resumes() {
    let cfg = tiny();
    let dir = tempfile::tempdir().expect("tempdir");
    let opts = options(dir.path(), false);
    let val = cfg
        .data
        .collect(cfg.net.horizon_m, true, &|_, _| {})
        .expect("validation windows");
    assert!(!val.is_empty());
    let fresh = MapPredictor::init(PredictorMeta::new(cfg.net.clone()), cfg.seed).expect("init");
    let before = evaluate(&fresh, &val, 8).expect("evaluate");
    let mut epochs = Vec::new();
    let p = train(&cfg, &opts, &mut |p| {
        if let aim_policy::predict::train::Progress::Epoch(r) = p {
            epochs.push(r);
        }
    })
    .expect("train");
    assert_eq!(epochs.len(), 2);
    let after = p.meta.validation.clone().expect("validation metrics");
    assert_eq!(after, epochs[1].validation);
    assert!(
        after.loss < before.loss,
        "validation loss {} after training, {} before",
        after.loss,
        before.loss
    );
    assert!(after.band_cells > 0 && after.free_fraction > 0.0);
    assert!(
        after.world_iou > before.world_iou && after.world_iou <= 1.0,
        "the predicted world overlaps the peek more after training: {} after, {} before",
        after.world_iou,
        before.world_iou
    );
    assert!(after.world_cells_ratio > 0.0);
    let weights = aim_policy::predict::train::weights_path(dir.path());
    assert!(weights.exists() && dir.path().join("curves.png").exists());
    assert!(dir.path().join("curves.svg").exists());

    // Resuming to 3 epochs runs one more and keeps the first two rows.
    let more = PredictorTrainConfig {
        epochs: 3,
        ..cfg.clone()
    };
    let resumed = TrainOptions {
        resume: true,
        ..opts
    };
    let mut ran = 0;
    let p = train(&more, &resumed, &mut |p| {
        ran += usize::from(matches!(p, aim_policy::predict::train::Progress::Epoch(_)));
    })
    .expect("resume");
    assert_eq!((ran, p.meta.epochs_done), (1, 3));
    let csv = std::fs::read_to_string(dir.path().join("curves.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 4, "{csv}");
    // A resume with another network is refused.
    let other = PredictorTrainConfig {
        net: PredictorConfig {
            widths: [4, 8, 8, 16],
            ..cfg.net.clone()
        },
        epochs: 4,
        ..cfg
    };
    let e = train(&other, &resumed, &mut |_| {}).expect_err("another net");
    assert!(e.to_string().contains("[net]"), "{e}");
    // So is one with other data (it would train on other windows).
    let other_data = PredictorTrainConfig {
        data: DataConfig {
            episodes: 4,
            ..more.data.clone()
        },
        epochs: 4,
        ..more.clone()
    };
    let e = train(&other_data, &resumed, &mut |_| {}).expect_err("other data");
    assert!(e.to_string().contains("[data]"), "{e}");
}

/// The largest difference between two predictors' weights, by name.
fn weight_gap(a: &MapPredictor, b: &MapPredictor) -> f32 {
    let (a, b) = (
        a.varmap.data().lock().expect("a"),
        b.varmap.data().lock().expect("b"),
    );
    assert_eq!(a.len(), b.len());
    a.iter()
        .map(|(name, v)| {
            let w = b.get(name).expect("the same names");
            (v.as_tensor() - w.as_tensor())
                .and_then(|d| d.abs()?.flatten_all()?.max(0)?.to_scalar::<f32>())
                .expect("difference")
        })
        .fold(0.0, f32::max)
}

/// `init` starts a run of another band from a trained predictor's weights
/// (so a run that barely moves them ends where that one did); another
/// network's weights are refused.
#[test]
fn a_run_from_init_starts_from_the_weights_it_names() {
    let cfg = PredictorTrainConfig {
        epochs: 1,
        ..tiny()
    };
    let first_dir = tempfile::tempdir().expect("tempdir");
    let first = train(&cfg, &options(first_dir.path(), false), &mut |_| {}).expect("train");
    let init = aim_policy::predict::train::weights_path(first_dir.path());
    let wider = PredictorTrainConfig {
        net: PredictorConfig {
            horizon_m: 2.0,
            ..cfg.net.clone()
        },
        lr: 1e-12,
        final_lr: 1e-12,
        init: Some(init.clone()),
        ..cfg.clone()
    };
    let dir = tempfile::tempdir().expect("tempdir");
    let tuned = train(&wider, &options(dir.path(), false), &mut |_| {}).expect("train from init");
    assert_eq!((tuned.meta.net.horizon_m, tuned.meta.epochs_done), (2.0, 1));
    assert!(weight_gap(&tuned, &first) < 1e-6, "not the init's weights");
    let random =
        MapPredictor::init(PredictorMeta::new(wider.net.clone()), wider.seed).expect("init");
    assert!(weight_gap(&tuned, &random) > 1e-3, "random weights");
    let other = PredictorTrainConfig {
        net: PredictorConfig {
            widths: [4, 8, 8, 16],
            ..wider.net.clone()
        },
        ..wider
    };
    let e = train(
        &other,
        &options(tempfile::tempdir().expect("tempdir").path(), false),
        &mut |_| {},
    )
    .expect_err("other widths");
    assert!(e.to_string().contains("widths"), "{e}");
}

/// A run stopped inside an epoch checkpoints and returns; resumed, it skips
/// the minibatches done and ends as a run of its epochs, the checkpoint
/// gone, with the weights of the unbroken run to the bit (Adam's moments
/// come back from `optimizer.bin`). Without the stop it takes checkpoints as
/// it goes.
#[test]
fn a_run_stopped_inside_an_epoch_resumes_from_its_checkpoint() {
    use aim_policy::predict::train::{checkpoint_path, weights_path, Progress};
    use std::sync::atomic::Ordering;
    let cfg = tiny();
    let dir = tempfile::tempdir().expect("tempdir");
    let opts = options(dir.path(), false);
    let stop = std::sync::Arc::clone(&opts.stop);
    let (mut total, mut checkpoints) = (0, Vec::new());
    let stopped = train(&cfg, &opts, &mut |p| match p {
        Progress::Batch {
            epoch,
            done,
            total: t,
            ..
        } => {
            total = t;
            if (epoch, done) == (2, 2) {
                stop.store(true, Ordering::Relaxed);
            }
        }
        Progress::Checkpoint {
            epoch,
            done,
            stopped,
        } => checkpoints.push((epoch, done, stopped)),
        _ => {}
    })
    .expect("stopped");
    assert!(total > 3, "the test needs an epoch of several minibatches");
    assert_eq!(checkpoints, [(2, 2, true)]);
    let partial = stopped
        .meta
        .partial
        .clone()
        .expect("stopped inside epoch 2");
    assert_eq!((stopped.meta.epochs_done, partial.batches_done), (1, 2));
    assert!(partial.cells_sum > 0.0 && partial.loss_sum > 0.0);
    let checkpoint = checkpoint_path(dir.path());
    let on_disk = MapPredictor::load(&checkpoint).expect("the checkpoint");
    assert_eq!(on_disk.meta, stopped.meta);
    let finished = MapPredictor::load(&weights_path(dir.path())).expect("epoch 1");
    assert_eq!(
        (finished.meta.epochs_done, finished.meta.partial),
        (1, None)
    );

    // Resumed: the rest of epoch 2 only, from the checkpoint's weights.
    let resumed = options(dir.path(), true);
    let mut batches = Vec::new();
    let p = train(&cfg, &resumed, &mut |p| {
        if let Progress::Batch { epoch, done, .. } = p {
            batches.push((epoch, done));
        }
    })
    .expect("resume");
    let expected: Vec<_> = (3..=total).map(|b| (2, b)).collect();
    assert_eq!(batches, expected);
    assert_eq!((p.meta.epochs_done, p.meta.partial.clone()), (2, None));
    assert!(
        !checkpoint.exists(),
        "a finished epoch removes the checkpoint"
    );
    let csv = std::fs::read_to_string(dir.path().join("curves.csv")).expect("csv");
    assert_eq!(csv.lines().count(), 3, "{csv}");
    let row2: Vec<f64> = csv
        .lines()
        .nth(2)
        .expect("epoch 2")
        .split(',')
        .map(|v| v.parse().expect("a number"))
        .collect();
    assert!(
        row2[2].is_finite() && row2[2] > 0.0,
        "epoch 2's train loss counts its first minibatches: {csv}"
    );

    // Checkpoints as it goes: every minibatch at a zero interval, none after
    // an epoch's last.
    let dir = tempfile::tempdir().expect("tempdir");
    let mut opts = options(dir.path(), false);
    opts.checkpoint_every = std::time::Duration::ZERO;
    let mut taken = 0;
    let straight = train(&cfg, &opts, &mut |p| {
        taken += usize::from(matches!(p, Progress::Checkpoint { stopped: false, .. }));
    })
    .expect("train");
    assert_eq!(taken, 2 * (total - 1));
    assert_eq!(straight.meta.epochs_done, 2);
    assert!(!checkpoint_path(dir.path()).exists());
    assert_eq!(weight_gap(&straight, &p), 0.0, "the unbroken run's weights");
}

#[test]
fn a_predicted_world_teacher_needs_a_predictor_and_nothing_else_takes_one() {
    let mut cfg = aim_policy::train::TrainConfig::teacher();
    cfg.validate().expect("the shipped recipe");
    cfg.teacher.world = aim_eval::RolloutWorld::Predicted;
    let e = cfg.validate().expect_err("no predictor");
    assert!(e.to_string().contains("teacher_predictor"), "{e}");
    cfg.teacher_predictor = Some("p.safetensors".into());
    cfg.validate().expect("a predictor");
    cfg.teacher.world = aim_eval::RolloutWorld::Truth;
    let e = cfg.validate().expect_err("a predictor without its world");
    assert!(e.to_string().contains("teacher_predictor"), "{e}");
    cfg.dagger_rounds = 0;
    let e = cfg
        .validate()
        .expect_err("a predictor without DAgger or its world");
    assert!(e.to_string().contains("teacher_predictor"), "{e}");
}
