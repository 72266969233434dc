//! Checkpoints: a resumed session holds exactly the saved networks, targets, Adam moments,
//! counters, generator and curve, and goes on from there; the outputs are all written.

use std::collections::HashMap;
use std::path::PathBuf;

use turncoat_host::stack::on_large_stack;
use turncoat_host::train::session::Session;
use turncoat_host::train::{contract::Algo, options::TrainOptions};
use turncoat_kernel::Scenario;

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("train-{name}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn options(algo: Algo, out: PathBuf, steps: u64) -> TrainOptions {
    let mut opts = TrainOptions::new(Scenario::new(2, 0, 1).unwrap(), algo, steps, 3, out);
    opts.eval_every = 1_000;
    opts.eval_episodes = 10;
    opts.envs = 4;
    // EPyMARL's episode-runner ratio: a short run needs every update it can get.
    opts.updates_per_episode = 1.0;
    opts.q_config.epsilon_anneal_steps = 2_000;
    opts
}

fn tensors(session: &Session) -> HashMap<String, Vec<f32>> {
    let mut map = HashMap::new();
    session.algorithm.export(&mut map).unwrap();
    map.into_iter().map(|(k, t)| (k, t.flatten_all().unwrap().to_vec1::<f32>().unwrap())).collect()
}

#[test]
fn checkpoint_round_trips_and_the_run_continues() {
    on_large_stack(|| {
        for algo in [Algo::Qmix, Algo::Vdn] {
            let out = scratch(algo.name());
            let mut first = Session::new(options(algo, out.clone(), 2_500)).unwrap();
            let done = first.run().unwrap();
            assert!(done.counters.env_steps >= 2_500 && done.counters.updates > 0);
            for file in ["metrics.csv", "curve.svg", "curve.png", "victim.blob", "victim-best.blob", "checkpoint.json"]
            {
                assert!(out.join(file).is_file(), "{algo:?}: no {file}");
            }
            let csv = std::fs::read_to_string(out.join("metrics.csv")).unwrap();
            assert_eq!(csv.lines().count(), 1 + done.metrics.len());

            let mut opts = options(algo, out.clone(), 5_000);
            opts.resume = true;
            let mut resumed = Session::new(opts).unwrap();
            assert_eq!(resumed.counters, first.counters);
            assert_eq!(resumed.rng, first.rng);
            assert_eq!(resumed.metrics, first.metrics);
            assert_eq!(resumed.algorithm.state().unwrap(), first.algorithm.state().unwrap());
            let (saved, loaded) = (tensors(&first), tensors(&resumed));
            assert!(saved.keys().any(|k| k.starts_with("adam.m.")), "{:?}", saved.keys());
            assert_eq!(saved, loaded, "{algo:?}: tensors differ after the round trip");

            let more = resumed.run().unwrap();
            assert!(more.counters.env_steps >= 5_000);
            assert!(more.counters.episodes > done.counters.episodes);
            assert_eq!(&more.metrics[..done.metrics.len()], &done.metrics[..]);
            assert!(more.metrics.len() > done.metrics.len());
        }
    });
}

#[test]
fn resume_refuses_another_algorithm() {
    on_large_stack(|| {
        let out = scratch("mismatch");
        Session::new(options(Algo::Vdn, out.clone(), 500)).unwrap().run().unwrap();
        let mut opts = options(Algo::Qmix, out, 1_000);
        opts.resume = true;
        let err = Session::new(opts).err().expect("a QMIX resume of a VDN run is refused");
        assert!(format!("{err:#}").contains("checkpoint is vdn"), "{err:#}");
    });
}

/// A run stopped at a checkpoint and resumed ends with exactly the networks, optimiser
/// moments, counters, curve and policy blob of the uninterrupted run: for QMIX and VDN
/// because the checkpoint holds the replay buffer (without it the resumed run would sample
/// other episodes), for MAPPO because it is on-policy. The stop is at an evaluation, so
/// the stopped run's curve is a prefix of the whole one.
#[test]
fn a_resumed_run_reproduces_the_uninterrupted_run() {
    on_large_stack(|| {
        for (algo, stop, steps) in [(Algo::Qmix, 2_000, 4_000), (Algo::Vdn, 2_000, 4_000), (Algo::Mappo, 1_000, 3_000)]
        {
            resume_reproduces(algo, stop, steps);
        }
    });
}

fn resume_reproduces(algo: Algo, stop: u64, steps: u64) {
    {
        let name = algo.name();
        let whole_dir = scratch(&format!("{name}-whole"));
        let mut whole = Session::new(options(algo, whole_dir.clone(), steps)).unwrap();
        whole.run().unwrap();

        let split_dir = scratch(&format!("{name}-split"));
        let mut first = Session::new(options(algo, split_dir.clone(), stop)).unwrap();
        first.run().unwrap();
        let replays: Vec<String> = std::fs::read_dir(&split_dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with("replay-"))
            .collect();
        let expected = if algo == Algo::Mappo {
            vec![]
        } else {
            // One buffer file, the last checkpoint's: the earlier ones were deleted.
            assert!(first.counters.updates > 0, "{name}: the stopped run never learned from its buffer");
            vec![format!("replay-{}.bin", first.counters.env_steps)]
        };
        assert_eq!(replays, expected, "{name}");
        let mut opts = options(algo, split_dir.clone(), steps);
        opts.resume = true;
        let mut resumed = Session::new(opts).unwrap();
        resumed.run().unwrap();

        assert_eq!(tensors(&resumed), tensors(&whole), "{name}");
        let blob = |dir: &PathBuf| std::fs::read(dir.join("victim.blob")).unwrap();
        assert_eq!(blob(&split_dir), blob(&whole_dir), "{name}");
        assert_eq!(resumed.rng, whole.rng, "{name}");
        let strip = |s: &Session| -> Vec<_> { s.metrics.iter().map(|r| (r.steps, r.test)).collect() };
        assert_eq!(strip(&resumed), strip(&whole), "{name}");
        let (a, b) = (resumed.counters, whole.counters);
        assert_eq!(
            (a.env_steps, a.episodes, a.updates, a.next_eval),
            (b.env_steps, b.episodes, b.updates, b.next_eval),
            "{name}"
        );
    }
}

/// A checkpoint's buffer file that is missing, or is another run's, is refused on resume
/// with an error naming it; the checkpoint stays as it was.
#[test]
fn a_resume_without_its_buffer_file_is_refused() {
    on_large_stack(|| {
        let out = scratch("replay-missing");
        let mut first = Session::new(options(Algo::Qmix, out.clone(), 1_000)).unwrap();
        first.run().unwrap();
        let replay = out.join(format!("replay-{}.bin", first.counters.env_steps));
        let bytes = std::fs::read(&replay).unwrap();
        let mut opts = options(Algo::Qmix, out.clone(), 2_000);
        opts.resume = true;
        std::fs::remove_file(&replay).unwrap();
        let err = Session::new(opts.clone()).err().expect("a resume without its buffer is refused");
        assert!(format!("{err:#}").contains("replay buffer") && format!("{err:#}").contains("missing"), "{err:#}");
        std::fs::write(&replay, &bytes[..bytes.len() / 2]).unwrap();
        let err = Session::new(opts.clone()).err().expect("a cut buffer is refused");
        assert!(format!("{err:#}").contains("ends early"), "{err:#}");
        std::fs::write(&replay, &bytes).unwrap();
        assert!(Session::new(opts).is_ok());
    });
}
