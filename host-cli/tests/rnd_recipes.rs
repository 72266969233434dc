//! The RND recipes on the host: the released code's single-state predictor update against an
//! independent f64 re-implementation of PyTorch's, what accumulated gradients do to a repeated
//! state, and the command line's refusals across recipes.

use std::path::PathBuf;
use std::process::Command;

use turncoat_host::rnd::net::RndNet;
use turncoat_host::rnd::recipe::Gradients;
use turncoat_host::rnd::step_trainer::StepTrainer;
use turncoat_kernel::rng::KernelRng;

/// PyTorch's `RND` of the released code, in f64: three `nn.Linear` layers (ReLU between),
/// `Phi = ((f_hat(x) - f(x))^2).sum()`, `Phi.backward()` into `.grad` buffers that are zeroed
/// only if `zero_grad` is set, and `torch.optim.Adam(lr=1e-4)` (betas 0.9, 0.999, eps 1e-8,
/// `step_size = lr / (1 - b1^t)`, `denom = sqrt(v) / sqrt(1 - b2^t) + eps`).
struct Reference {
    layers: [(usize, usize); 3],
    target: Vec<f64>,
    predictor: Vec<f64>,
    grad: Vec<f64>,
    m: Vec<f64>,
    v: Vec<f64>,
    t: i32,
    zero_grad: bool,
}

impl Reference {
    fn layer<'a>(&self, params: &'a [f64], k: usize) -> (&'a [f64], &'a [f64], usize) {
        let at: usize = self.layers[..k].iter().map(|&(i, o)| i * o + o).sum();
        let (i, o) = self.layers[k];
        (&params[at..at + i * o], &params[at + i * o..at + i * o + o], at)
    }

    /// Activations of every layer (input first).
    fn forward(&self, params: &[f64], x: &[f64]) -> Vec<Vec<f64>> {
        let mut acts = vec![x.to_vec()];
        for k in 0..3 {
            let (w, b, _) = self.layer(params, k);
            let (i, o) = self.layers[k];
            let input = &acts[k];
            let y: Vec<f64> = (0..o)
                .map(|r| {
                    let z = b[r] + (0..i).map(|c| w[r * i + c] * input[c]).sum::<f64>();
                    if k < 2 {
                        z.max(0.0)
                    } else {
                        z
                    }
                })
                .collect();
            acts.push(y);
        }
        acts
    }

    fn potential(&self, x: &[f64]) -> f64 {
        let p = self.forward(&self.predictor, x);
        let t = self.forward(&self.target, x);
        p[3].iter().zip(&t[3]).map(|(a, b)| (a - b).powi(2)).sum()
    }

    /// `Ri = rnd.get_reward(x); rnd.update(Ri)`: returns `Ri`.
    // Index loops spell out the sums of backpropagation as written by hand.
    #[allow(clippy::needless_range_loop)]
    fn update(&mut self, x: &[f64]) -> f64 {
        let phi = self.potential(x);
        if self.zero_grad {
            self.grad.iter_mut().for_each(|g| *g = 0.0);
        }
        let acts = self.forward(&self.predictor, x);
        let target = self.forward(&self.target, x);
        let mut delta: Vec<f64> = acts[3].iter().zip(&target[3]).map(|(p, t)| 2.0 * (p - t)).collect();
        for k in (0..3).rev() {
            let (i, o) = self.layers[k];
            let (w, _, at) = self.layer(&self.predictor, k);
            let w = w.to_vec();
            for r in 0..o {
                for c in 0..i {
                    self.grad[at + r * i + c] += delta[r] * acts[k][c];
                }
                self.grad[at + i * o + r] += delta[r];
            }
            if k > 0 {
                delta = (0..i)
                    .map(|c| if acts[k][c] > 0.0 { (0..o).map(|r| delta[r] * w[r * i + c]).sum() } else { 0.0 })
                    .collect();
            }
        }
        self.t += 1;
        let (b1, b2) = (0.9f64, 0.999f64);
        let step_size = 1e-4 / (1.0 - b1.powi(self.t));
        let bias2 = (1.0 - b2.powi(self.t)).sqrt();
        for j in 0..self.predictor.len() {
            let g = self.grad[j];
            self.m[j] = b1 * self.m[j] + (1.0 - b1) * g;
            self.v[j] = b2 * self.v[j] + (1.0 - b2) * g * g;
            self.predictor[j] -= step_size * self.m[j] / (self.v[j].sqrt() / bias2 + 1e-8);
        }
        phi
    }
}

/// The released code's networks for `victims` victims (width 124, torch's initialisation).
fn release_pair(victims: usize, gradients: Gradients) -> (StepTrainer, Reference) {
    let target = RndNet::new(victims, 124, &mut KernelRng::new(7, 41)).unwrap().to_blob().unwrap();
    let predictor = RndNet::new(victims, 124, &mut KernelRng::new(7, 42)).unwrap().to_blob().unwrap();
    let trainer = StepTrainer::from_blobs(&target, &predictor, gradients).unwrap();
    let widen = |v: &[f32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
    let n = trainer.predictor.params.len();
    let reference = Reference {
        layers: trainer.predictor.layers,
        target: widen(&trainer.target.params),
        predictor: widen(&trainer.predictor.params),
        grad: vec![0.0; n],
        m: vec![0.0; n],
        v: vec![0.0; n],
        t: 0,
        zero_grad: gradients == Gradients::Zeroed,
    };
    (trainer, reference)
}

/// A fixed sequence of map-coordinate states of 6 victims (0..32, rounded to 0.01 as the
/// released code does), a third of them one repeated state.
fn states(n: usize) -> Vec<Vec<f32>> {
    let mut rng = KernelRng::new(5, 3);
    let repeated: Vec<f32> = (0..12).map(|k| 4.0 + k as f32).collect();
    (0..n)
        .map(|i| {
            if i % 3 == 0 {
                repeated.clone()
            } else {
                (0..12).map(|_| (rng.unit_f32() * 3200.0).round() / 100.0).collect()
            }
        })
        .collect()
}

#[test]
fn the_released_update_matches_pytorchs_in_f64_over_200_states() {
    for gradients in [Gradients::Accumulated, Gradients::Zeroed] {
        let (mut trainer, mut reference) = release_pair(6, gradients);
        for (k, x) in states(200).iter().enumerate() {
            let ours = trainer.update(x).unwrap();
            let theirs = reference.update(&x.iter().map(|&v| f64::from(v)).collect::<Vec<_>>());
            let relative = (f64::from(ours) - theirs).abs() / theirs.abs().max(1e-6);
            assert!(relative <= 1e-4, "{gradients:?} state {k}: Phi {ours} vs reference {theirs}");
        }
    }
}

/// One state learned over and over: with zeroed gradients its potential falls tenfold and
/// stays down; with the released code's accumulated ones the summed gradient carries the
/// predictor past the minimum, so the potential rises again, tenfold over its lowest value:
/// it does not settle.
#[test]
fn accumulated_gradients_do_not_let_a_repeated_state_settle() {
    let x: Vec<f32> = (0..12).map(|k| 3.0 + 2.0 * k as f32).collect();
    let run = |gradients| {
        let (mut trainer, _) = release_pair(6, gradients);
        (0..3000).map(|_| trainer.update(&x).unwrap()).collect::<Vec<f32>>()
    };
    let summary =
        |p: &[f32]| -> String { p.iter().step_by(150).map(|v| format!("{v:.3}")).collect::<Vec<_>>().join(" ") };
    let zeroed = run(Gradients::Zeroed);
    eprintln!("zeroed: {}", summary(&zeroed));
    let late = zeroed[2000..].iter().copied().fold(0.0f32, f32::max);
    assert!(late < 0.1 * zeroed[0], "zeroed: {}", summary(&zeroed));
    let accumulated = run(Gradients::Accumulated);
    eprintln!("accumulated: {}", summary(&accumulated));
    let (lowest_at, lowest) =
        accumulated.iter().copied().enumerate().fold((0, f32::INFINITY), |b, (i, v)| if v < b.1 { (i, v) } else { b });
    let after = accumulated[lowest_at..].iter().copied().fold(0.0f32, f32::max);
    assert!(after > 10.0 * lowest.max(1e-6), "accumulated: lowest {lowest} at {lowest_at}; {}", summary(&accumulated));
}

fn turncoat(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_turncoat")).args(args).output().unwrap()
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("turncoat-rnd-recipes-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Pre-training under a recipe writes its settings and statistics; a run of another recipe
/// refuses the folder (naming both), a fresh recipe refuses any folder, a bad recipe names
/// the switches; a short `release` run trains and `evaluate` reads its folder back.
#[test]
fn the_cli_keeps_recipes_apart() {
    let base = ["--victim-policy", "qmix-6m", "--map", "6m", "--traitors", "2"];
    let rnd = scratch("pretrain");
    let out = turncoat(
        &[
            &["pretrain-rnd"][..],
            &base,
            &["--steps", "3000", "--rnd-recipe", "normalised", "--out", rnd.to_str().unwrap()],
        ]
        .concat(),
    );
    assert!(out.status.success(), "{}", stderr(&out));
    for file in ["rnd-settings.blob", "rnd-normaliser.json", "rnd-recipe.txt", "rnd-target.blob"] {
        assert!(rnd.join(file).is_file(), "{file}");
    }
    let train = |extra: &[&str], out: &str| {
        turncoat(
            &[
                &["train-traitors"][..],
                &base,
                &["--method", "cuda2", "--steps", "600", "--eval-episodes", "4", "--eval-every", "600", "--out", out],
                extra,
            ]
            .concat(),
        )
    };
    let dir = rnd.to_str().unwrap();
    let refused = train(&["--rnd", dir], scratch("paper").to_str().unwrap());
    assert!(!refused.status.success());
    assert!(
        stderr(&refused).contains("recipe normalised") && stderr(&refused).contains("--rnd-recipe paper"),
        "{}",
        stderr(&refused)
    );
    let fresh = train(&["--rnd", dir, "--rnd-recipe", "release"], scratch("fresh").to_str().unwrap());
    assert!(stderr(&fresh).contains("init=fresh"), "{}", stderr(&fresh));
    let bad = train(&["--rnd-recipe", "release,gradients=sometimes"], scratch("bad").to_str().unwrap());
    assert!(stderr(&bad).contains("gradients=zeroed|accumulated"), "{}", stderr(&bad));
    assert!(!scratch("bad").exists(), "a refused run writes nothing");

    let run = scratch("release");
    let ok = train(&["--rnd-recipe", "release"], run.to_str().unwrap());
    assert!(ok.status.success(), "{}", stderr(&ok));
    assert_eq!(std::fs::read_to_string(run.join("rnd-recipe.txt")).unwrap().trim(), "release");
    // The released recipe's predictor takes one Adam step on every state the training
    // episodes reach: each step's and each reset's (test episodes excepted).
    let checkpoint: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("checkpoint.json")).unwrap()).unwrap();
    let state = &checkpoint["state"];
    let reached = state["counters"]["env_steps"].as_u64().unwrap() + state["counters"]["episodes"].as_u64().unwrap();
    assert_eq!(state["side"]["adam_steps"].as_u64(), Some(reached), "{}", state["side"]);
    let evaluate = |recipe: &str| {
        turncoat(
            &[
                &["evaluate"][..],
                &base,
                &["--traitor-policy", run.join("traitor.blob").to_str().unwrap(), "--method", "cuda2"],
                &["--rnd", run.to_str().unwrap(), "--rnd-recipe", recipe, "--episodes", "3", "--json"],
            ]
            .concat(),
        )
    };
    let read = evaluate("release");
    assert!(read.status.success(), "{}", stderr(&read));
    let wrong = evaluate("paper");
    assert!(!wrong.status.success() && stderr(&wrong).contains("recipe release"), "{}", stderr(&wrong));
}
