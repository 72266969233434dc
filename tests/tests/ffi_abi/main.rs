//! The C ABI called from Rust: it must agree with the kernel called directly, refuse every
//! misuse with its status while leaving the environment bit for bit as it was, and keep
//! its status numbers and struct layouts. One file per concern:
//!
//! - `agreement`: the ABI gives the kernel's bits (episodes, snapshots, potentials, blobs);
//! - `refusals`: every misuse is refused with its status and changes nothing;
//! - `batch`: the batched step agrees with single steps and isolates failures;
//! - `edges`: thread counts, NULL and overlapping buffers, a poisoned vector's cause and a
//!   refused reset, each refusal changing nothing;
//! - `rollback`: restoring the snapshot of `K` steps back and re-stepping gives the same
//!   hashes and results at every step (GGRS's sync test);
//! - `stability`: status numbers and struct sizes, which are part of the ABI;
//! - `vector`: the vector environments agree with single environments for every thread
//!   count and refuse misuse without moving any environment.
//!
//! This file holds what they share: a traitor-env handle freed on drop, the test networks
//! and the kernel-side twin of an ABI environment.

#[path = "../ffi_support/mod.rs"]
mod ffi_support;

mod agreement;
mod batch;
mod edges;
mod refusals;
mod rollback;
mod stability;
mod vector;

use std::ffi::{c_char, CStr};
use std::ptr;

use turncoat::*;
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::sim::heuristic::Behaviour;
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::rnd::Rnd;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::tmdp::traitor_env::TraitorEnv;
use turncoat_kernel::{Scenario, Team, World};

use turncoat_status as S;

/// A traitor env made through the ABI, freed on drop.
struct Traitor(*mut turncoat_traitor_env);

impl Drop for Traitor {
    fn drop(&mut self) {
        // SAFETY: from turncoat_traitor_env_new, freed once.
        unsafe { turncoat_traitor_env_free(self.0) };
    }
}

struct Blobs {
    victim: Vec<u8>,
    target: Vec<u8>,
    predictor: Vec<u8>,
}

fn blobs(scenario: &Scenario) -> Blobs {
    let (target, predictor) = ffi_support::rnd_blobs(scenario.victims());
    Blobs { victim: ffi_support::victim_blob(scenario), target, predictor }
}

fn desc(victims: u32, traitors: u32, enemies: u32, seed: u64, method: turncoat_method) -> turncoat_scenario {
    turncoat_scenario { victims, traitors, enemies, seed, method: method as u32, ..Default::default() }
}

fn new_traitor(d: &turncoat_scenario, b: Option<&Blobs>) -> Result<Traitor, S> {
    let (v, t, p): (&[u8], &[u8], &[u8]) = match b {
        Some(b) => (&b.victim, &b.target, &b.predictor),
        None => (&[], &[], &[]),
    };
    let ptr_or_null = |s: &[u8]| {
        if s.is_empty() {
            ptr::null()
        } else {
            s.as_ptr()
        }
    };
    let mut out = ptr::null_mut();
    // SAFETY: every pointer is live for the call.
    let status = unsafe {
        turncoat_traitor_env_new(d, ptr_or_null(v), v.len(), ptr_or_null(t), t.len(), ptr_or_null(p), p.len(), &mut out)
    };
    if status == S::Ok {
        assert!(!out.is_null());
        Ok(Traitor(out))
    } else {
        assert!(out.is_null(), "a failed _new sets *out to NULL");
        Err(status)
    }
}

impl Traitor {
    fn sizes(&self) -> turncoat_sizes {
        let mut s = turncoat_sizes::default();
        // SAFETY: live handle, local output.
        assert_eq!(unsafe { turncoat_traitor_env_sizes(self.0, &mut s) }, S::Ok);
        s
    }
    fn hash(&self) -> u64 {
        let mut h = 0;
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_traitor_env_hash(self.0, &mut h) }, S::Ok);
        h
    }
    fn snapshot(&self) -> Vec<u8> {
        let mut buf = vec![0u8; TURNCOAT_SNAPSHOT_MAX_BYTES];
        let mut n = 0;
        // SAFETY: as above.
        let status = unsafe { turncoat_traitor_env_snapshot(self.0, buf.as_mut_ptr(), buf.len(), &mut n) };
        assert_eq!(status, S::Ok);
        buf.truncate(n);
        buf
    }
    fn obs(&self) -> Vec<f32> {
        let s = self.sizes();
        let mut v = vec![0.0; s.agents * s.obs_size];
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_traitor_env_observations(self.0, v.as_mut_ptr(), v.len()) }, S::Ok);
        v
    }
    fn state(&self) -> Vec<f32> {
        let s = self.sizes();
        let mut v = vec![0.0; s.state_size];
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_traitor_env_state(self.0, v.as_mut_ptr(), v.len()) }, S::Ok);
        v
    }
    fn masks(&self) -> Vec<u8> {
        let s = self.sizes();
        let mut v = vec![9; s.agents * s.n_actions];
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_traitor_env_action_masks(self.0, v.as_mut_ptr(), v.len()) }, S::Ok);
        v
    }
    fn step(&self, actions: &[u8]) -> Result<turncoat_traitor_step_result, S> {
        let mut r = std::mem::MaybeUninit::uninit();
        // SAFETY: as above.
        let status = unsafe { turncoat_traitor_env_step(self.0, actions.as_ptr(), actions.len(), r.as_mut_ptr()) };
        // SAFETY: written on success.
        if status == S::Ok {
            Ok(unsafe { r.assume_init() })
        } else {
            Err(status)
        }
    }
    fn last(&self) -> turncoat_traitor_step_result {
        let mut r = std::mem::MaybeUninit::uninit();
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_traitor_env_last_step(self.0, r.as_mut_ptr()) }, S::Ok);
        // SAFETY: written on success.
        unsafe { r.assume_init() }
    }
    fn potentials(&self) -> (f32, f32) {
        let (mut stored, mut current) = (-1.0, -1.0);
        // SAFETY: as above.
        assert_eq!(unsafe { turncoat_traitor_env_potential(self.0, &mut stored, &mut current) }, S::Ok);
        (stored, current)
    }
}

fn last_error() -> String {
    let mut buf = [0 as c_char; 512];
    let mut n = 0;
    // SAFETY: local buffer.
    unsafe { turncoat_last_error_message(buf.as_mut_ptr(), buf.len(), &mut n) };
    // SAFETY: NUL-terminated by the call.
    unsafe { CStr::from_ptr(buf.as_ptr()) }.to_str().unwrap().to_owned()
}

/// Picks an available action per agent from a mask, with a seeded generator.
fn pick(masks: &[u8], n_actions: usize, rng: &mut KernelRng) -> Vec<u8> {
    masks
        .chunks(n_actions)
        .map(|mask| {
            let available: Vec<u8> = (0..n_actions as u8).filter(|&a| mask[usize::from(a)] == 1).collect();
            available[rng.below(available.len() as u32) as usize]
        })
        .collect()
}

fn kernel_traitor_env(scenario: Scenario, seed: u64, b: &Blobs, mode: TraitorRewardMode) -> Box<TraitorEnv> {
    let policy = AgentPolicy::from_blob(&b.victim, &scenario, Team::Victims).unwrap();
    let rnd = Rnd::from_blobs(&b.target, &b.predictor, scenario.victims()).unwrap();
    Box::new(TraitorEnv::new(scenario, seed, policy, Some(rnd), mode, ShapingConfig::default()).unwrap())
}
