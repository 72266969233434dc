//! Rollback through the C ABI, in the style of GGRS's sync test: at every step `t >= K`,
//! the snapshot taken `K` steps earlier is restored into a second handle and the `K`
//! recorded actions re-stepped; every re-stepped result and hash must be the recorded one.

use super::*;

/// How many steps back every rollback goes.
const K: usize = 3;

/// A plain env made through the ABI, freed on drop.
struct Plain(*mut turncoat_env);

impl Drop for Plain {
    fn drop(&mut self) {
        // SAFETY: from turncoat_env_new, freed once.
        unsafe { turncoat_env_free(self.0) };
    }
}

impl Plain {
    fn new(d: &turncoat_scenario) -> Plain {
        let mut out = ptr::null_mut();
        // SAFETY: local description and output.
        assert_eq!(unsafe { turncoat_env_new(d, &mut out) }, S::Ok);
        Plain(out)
    }
    fn sizes(&self) -> turncoat_sizes {
        let mut s = turncoat_sizes::default();
        // SAFETY: live handle, local output.
        assert_eq!(unsafe { turncoat_env_sizes(self.0, &mut s) }, S::Ok);
        s
    }
    fn masks(&self) -> Vec<u8> {
        let s = self.sizes();
        let mut v = vec![9; s.agents * s.n_actions];
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_env_action_masks(self.0, v.as_mut_ptr(), v.len()) }, S::Ok);
        v
    }
    fn hash(&self) -> u64 {
        let mut h = 0;
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_env_hash(self.0, &mut h) }, S::Ok);
        h
    }
    fn snapshot(&self) -> Vec<u8> {
        let mut buf = vec![0u8; TURNCOAT_SNAPSHOT_MAX_BYTES];
        let mut n = 0;
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_env_snapshot(self.0, buf.as_mut_ptr(), buf.len(), &mut n) }, S::Ok);
        buf.truncate(n);
        buf
    }
    fn restore(&self, bytes: &[u8]) {
        // SAFETY: live handle, local bytes.
        assert_eq!(unsafe { turncoat_env_restore(self.0, bytes.as_ptr(), bytes.len()) }, S::Ok);
    }
    fn step(&self, actions: &[u8]) -> turncoat_env_step_result {
        let mut r = std::mem::MaybeUninit::uninit();
        // SAFETY: live handle, local actions and output.
        assert_eq!(unsafe { turncoat_env_step(self.0, actions.as_ptr(), actions.len(), r.as_mut_ptr()) }, S::Ok);
        // SAFETY: written on success.
        unsafe { r.assume_init() }
    }
}

impl Traitor {
    fn restore(&self, bytes: &[u8]) {
        // SAFETY: live handle, local bytes.
        assert_eq!(unsafe { turncoat_traitor_env_restore(self.0, bytes.as_ptr(), bytes.len()) }, S::Ok);
    }
}

/// The plain env (every ally acting, random valid actions), rolled back at every step.
#[test]
fn the_plain_env_rolls_back_and_re_steps_to_the_same_hashes() {
    for (victims, traitors, seed) in [(6, 1, 3), (8, 2, 4)] {
        let d = desc(victims, traitors, victims, seed, turncoat_method::MinusR);
        let env = Plain::new(&d);
        let copy = Plain::new(&desc(victims, traitors, victims, seed + 1000, turncoat_method::MinusR));
        let n_actions = env.sizes().n_actions;
        let mut rng = KernelRng::new(seed, 5);
        let (mut snapshots, mut hashes) = (vec![env.snapshot()], vec![env.hash()]);
        let (mut actions, mut results) = (Vec::new(), Vec::new());
        loop {
            let a = pick(&env.masks(), n_actions, &mut rng);
            let r = env.step(&a);
            actions.push(a);
            results.push(r);
            snapshots.push(env.snapshot());
            hashes.push(env.hash());
            let t = actions.len();
            if t >= K {
                copy.restore(&snapshots[t - K]);
                assert_eq!(copy.hash(), hashes[t - K]);
                for s in t - K..t {
                    let again = copy.step(&actions[s]);
                    assert_eq!(again.reward.to_bits(), results[s].reward.to_bits(), "seed {seed}: step {s}");
                    assert_eq!(again, results[s], "seed {seed}: step {s}");
                    assert_eq!(copy.hash(), hashes[s + 1], "seed {seed}: hash after step {s}");
                }
            }
            if r.outcome != turncoat_outcome::Running {
                break;
            }
        }
        assert!(actions.len() > K);
    }
}

/// The traitor env (network victims, RND, `cuda2`, random valid traitor actions), rolled
/// back at every step: the same hashes and the same step results, traitor rewards included.
#[test]
fn the_traitor_env_rolls_back_and_re_steps_to_the_same_hashes_and_rewards() {
    for (map, victims, traitors, seed) in [("6m", 6, 2, 9), ("8m", 8, 3, 10)] {
        let scenario = Scenario::from_map(map, traitors as usize).unwrap();
        let b = blobs(&scenario);
        let env = new_traitor(&desc(victims, traitors, victims, seed, turncoat_method::Cuda2), Some(&b)).unwrap();
        let copy =
            new_traitor(&desc(victims, traitors, victims, seed + 1000, turncoat_method::Cuda2), Some(&b)).unwrap();
        let n_actions = env.sizes().n_actions;
        let mut rng = KernelRng::new(seed, 5);
        let (mut snapshots, mut hashes) = (vec![env.snapshot()], vec![env.hash()]);
        let (mut actions, mut results) = (Vec::new(), Vec::new());
        loop {
            let a = pick(&env.masks(), n_actions, &mut rng);
            let r = env.step(&a).unwrap();
            actions.push(a);
            results.push(r);
            snapshots.push(env.snapshot());
            hashes.push(env.hash());
            let t = actions.len();
            if t >= K {
                copy.restore(&snapshots[t - K]);
                assert_eq!(copy.hash(), hashes[t - K]);
                assert_eq!(copy.potentials().0.to_bits(), results[t - K].phi.to_bits());
                for s in t - K..t {
                    let again = copy.step(&actions[s]).unwrap();
                    let want = &results[s];
                    assert_eq!(again.traitor_reward.to_bits(), want.traitor_reward.to_bits(), "seed {seed}: step {s}");
                    assert_eq!(again, *want, "seed {seed}: step {s}");
                    assert_eq!(copy.hash(), hashes[s + 1], "seed {seed}: hash after step {s}");
                }
            }
            if r.outcome != turncoat_outcome::Running {
                break;
            }
        }
        assert!(actions.len() > K);
        assert!(results.iter().any(|r| r.shaping != 0.0), "the RND shaping is live");
    }
}
