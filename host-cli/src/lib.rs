//! The host side of turncoat: the `turncoat` command line and everything around the kernel
//! that needs files, clocks, threads or growable buffers.
//!
//! The kernel (`turncoat-kernel`) is `no_std` and allocation-free: it steps the battle, runs
//! frozen networks and computes the Traitor MDP's reward. This crate plays and records
//! battles, trains the networks the kernel runs, and turns training runs into the paper's
//! experiment. It is built in floors, each reading the ones below it. `docs/DESIGN.md`
//! section 2 is the map of every folder and file.
//!
//! # Inputs and battles
//!
//! [`read_capped`] reads the files a user names up to a cap, [`shipped`] resolves a shipped
//! victim's name (`qmix-6m`) to its blob, and [`stack`] runs work on a thread whose stack
//! holds a kernel environment in debug builds. [`play`] plays episodes with scripted or
//! network allies and [`balance`] prints their balance table; [`replay`] is the replay file
//! and [`verify`] re-simulates one bit for bit; [`view`] writes a replay as one HTML player.
//! [`fixture`] has hand-wired networks for tests.
//!
//! # The team-environment seam
//!
//! [`env`](mod@env) is one team's view of a battle (its observations, state, masks and reward): the
//! victims in a kernel world (bare, or beside traitors drawn from a pool of frozen
//! policies), or the traitors in the kernel's traitor environment, behind one trait, so
//! every learner is written once for either team.
//!
//! # Learning
//!
//! [`train`] holds QMIX, VDN and MAPPO on candle with EPyMARL's settings, bottom up:
//! networks, optimiser, experience (many worlds stepped in lockstep, on rayon threads),
//! learners, and the run around them (session, evaluation, checkpoints). [`rnd`] trains the
//! RND predictor the kernel's potential reads, in pre-training and online, under each recipe.
//!
//! # The experiment
//!
//! [`traitors`] is the paper's experiment on top: what a traitor environment is built from,
//! the five methods, greedy evaluation on fixed test seeds with the paper's metrics, and the
//! traitors as a training session's trainee. [`study`] runs a grid of such runs as processes,
//! resumes it after a kill and summarises it over seeds; [`figures`] draws curves and
//! heat-maps; [`results_doc`] turns the committed results into `docs/RESULTS.md`. [`detect`]
//! is the first defence: a monitor that scores which allied units are traitors from what
//! their commander sees, and its leave-one-method-out benchmark; [`harden`] the second:
//! victims fine-tuned beside traitors, round after round, with fresh traitors trained
//! against them after each round.
//!
//! # The command line
//!
//! [`cli`] has one file per command; the binary `turncoat` is a thin wrapper over it.
//!
//! Every arrow points down a floor: the learners know nothing of the run around them
//! ([`train::contract`] is what they share), [`figures`] holds its own style
//! ([`figures::style`]) and writes through [`atomic`], and [`rnd`] knows nothing of traitors
//! (the RND pre-training, which builds traitor environments, is [`traitors::pretrain_rnd`]).

/// mimalloc instead of the system allocator, for every binary that links the host (the CLI,
/// its tests, the benches): candle allocates a fresh buffer per tensor op, and glibc hands
/// large freed buffers back to the kernel, so each op of a training update page-faults its
/// output in again (about a fifth of an update's time on `8m`). mimalloc keeps them.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

pub mod atomic;
pub mod balance;
pub mod cli;
pub mod detect;
pub mod env;
pub mod figures;
pub mod fixture;
pub mod harden;
pub mod machine;
pub mod play;
pub mod read_capped;
pub mod replay;
pub mod results_doc;
pub mod rnd;
pub mod shipped;
pub mod stack;
pub mod study;
pub mod train;
pub mod traitors;
pub mod verify;
pub mod view;
