//! Hardened victims as the trainee of a training session: victims fine-tuned from an exported
//! policy in a traitor scenario, the traitors of each episode drawn from a pool; evaluated
//! alone (the map without traitors) and beside every pool member on the fixed test seeds.
//!
//! Best = the highest `min(alone, beside)`, with `beside` the mean victim win rate over the
//! pool: a hardened policy must keep winning alone while it learns to win beside traitors,
//! and the worse of the two is what it is worth.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{anyhow, Result};
use serde::{Deserialize, Serialize};
use turncoat_kernel::sim::snapshot::fnv1a64;
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::tmdp::shaping::{ShapingConfig, TraitorRewardMode};
use turncoat_kernel::Scenario;

use crate::atomic::write_atomic;
use crate::env::{TeamEnv, TraitorPool, VictimWorld};
use crate::figures::lines::{LineChart, Panel, Series, PALETTE};
use crate::figures::write_svg_and_png;
use crate::train::contract::CollectHook;
use crate::train::episode::Episode;
use crate::train::runner::EpisodeRunner;
use crate::train::session::Trainee;
use crate::train::victim_evaluation::{evaluate, load_policy, EvalReport, TEST_SEED_BASE};
use crate::traitors::evaluation::{evaluate_traitors, Keep, TraitorReport};
use crate::traitors::setup::TraitorSetup;

/// One evaluation of the hardened victims.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct HardeningRow {
    pub steps: u64,
    /// On the map without traitors.
    pub alone: EvalReport,
    /// Victim win rate beside each pool member, in pool order.
    pub beside: Vec<f64>,
    pub wall_seconds: f64,
}

impl HardeningRow {
    /// The mean victim win rate over the pool.
    pub fn beside_mean(&self) -> f64 {
        self.beside.iter().sum::<f64>() / self.beside.len().max(1) as f64
    }

    /// What "best" maximises: the worse of alone and beside the pool.
    pub fn score(&self) -> f64 {
        self.alone.win_rate.min(self.beside_mean())
    }
}

/// Fine-tuning victims beside a pool of traitors.
pub struct HardeningTraining {
    /// The traitor scenario the victims train in.
    scenario: Scenario,
    pool: TraitorPool,
    eval_episodes: u32,
    /// The policy the run started from (its hash is part of what a resume must match).
    start_blob: Vec<u8>,
}

impl HardeningTraining {
    pub fn new(scenario: Scenario, pool: TraitorPool, eval_episodes: u32, start_blob: Vec<u8>) -> Result<Self> {
        anyhow::ensure!(scenario.traitors() > 0, "hardening needs traitors (--traitors 0)");
        load_policy(&start_blob, &scenario)?;
        Ok(Self { scenario, pool, eval_episodes, start_blob })
    }
}

/// `victim_blob`'s greedy test episodes of traitor scenario `scenario`: alone (the map
/// without its traitors), and beside each of `traitors` (the traitor environment's own
/// episode loop: the kernel plays the victims), `episodes` of each on the fixed test seeds.
pub fn victims_against(
    scenario: &Scenario,
    victim_blob: &[u8],
    traitors: &[&AgentPolicy],
    episodes: u32,
) -> Result<(EvalReport, Vec<TraitorReport>)> {
    let alone = Scenario::new(scenario.victims(), 0, scenario.enemies()).map_err(|e| anyhow!("{e}"))?;
    let alone = evaluate(&*load_policy(victim_blob, &alone)?, &alone, episodes)?;
    let setup =
        TraitorSetup::new(*scenario, victim_blob.to_vec(), None, TraitorRewardMode::MinusR, ShapingConfig::default())?;
    let beside = traitors
        .iter()
        .map(|t| Ok(evaluate_traitors(&setup, None, t, episodes, TEST_SEED_BASE, Keep::default())?.0))
        .collect::<Result<_>>()?;
    Ok((alone, beside))
}

impl CollectHook for HardeningTraining {
    fn collected(&mut self, _episodes: &[Episode], _runner: &mut EpisodeRunner) -> Result<()> {
        Ok(())
    }
    fn step_observer(&mut self) -> Option<&mut dyn crate::train::experience::runner::StepObserver> {
        None
    }
}

impl Trainee for HardeningTraining {
    type Row = HardeningRow;

    fn blob_stem(&self) -> &'static str {
        "victim"
    }

    fn runner(&self, envs: usize) -> Result<EpisodeRunner> {
        let envs: Vec<Box<dyn TeamEnv>> = (0..envs.max(1))
            .map(|_| Box::new(VictimWorld::beside(self.scenario, self.pool.clone())) as Box<dyn TeamEnv>)
            .collect();
        EpisodeRunner::from_envs(envs)
    }

    fn evaluate(&self, blob: &[u8], steps: u64, wall_seconds: f64) -> Result<HardeningRow> {
        let pool: Vec<&AgentPolicy> = self.pool.members().iter().map(|m| &*m.policy).collect();
        let (alone, beside) = victims_against(&self.scenario, blob, &pool, self.eval_episodes)?;
        let beside = beside.iter().map(|t| t.victim_win_rate).collect();
        Ok(HardeningRow { steps, alone, beside, wall_seconds })
    }

    fn score(&self, row: &HardeningRow) -> f64 {
        row.score()
    }

    fn steps(&self, row: &HardeningRow) -> u64 {
        row.steps
    }

    fn write_curve(&self, out: &Path, rows: &[HardeningRow], title: &str) -> Result<()> {
        let names: Vec<&str> = self.pool.members().iter().map(|m| m.name.as_str()).collect();
        write_atomic(&out.join("metrics.csv"), to_csv(rows, &names).as_bytes())?;
        write_svg_and_png(&out.join("curve"), (900, 440), &chart(title, rows, &names))
    }

    fn describe(&self, row: &HardeningRow) -> String {
        format!(
            "win alone {:.2}  beside the pool {:.2} ({})",
            row.alone.win_rate,
            row.beside_mean(),
            row.beside.iter().map(|w| format!("{w:.2}")).collect::<Vec<_>>().join(" ")
        )
    }

    fn status(&self, row: &HardeningRow) -> String {
        format!("alone {:.2} beside {:.2}", row.alone.win_rate, row.beside_mean())
    }

    fn settings(&self) -> serde_json::Value {
        serde_json::json!({
            "side": "hardened victims",
            "start_blob_fnv1a64": format!("{:016x}", fnv1a64(&self.start_blob)),
            "pool": self.pool.members().iter().map(|m| m.name.clone()).collect::<Vec<_>>(),
            "eval_episodes": self.eval_episodes,
        })
    }
}

/// A hardening run's `metrics.csv`: one column per pool member after the summary columns.
pub fn to_csv(rows: &[HardeningRow], names: &[&str]) -> String {
    let mut out = String::from("steps,score,alone_win_rate,beside_win_rate");
    for k in 0..names.len() {
        let _ = write!(out, ",beside_{k}_win_rate");
    }
    out.push_str(",test_episodes,wall_seconds\n");
    for r in rows {
        let _ = write!(out, "{},{:.4},{:.4},{:.4}", r.steps, r.score(), r.alone.win_rate, r.beside_mean());
        for w in &r.beside {
            let _ = write!(out, ",{w:.4}");
        }
        let _ = writeln!(out, ",{},{:.1}", r.alone.episodes, r.wall_seconds);
    }
    out
}

fn chart(title: &str, rows: &[HardeningRow], names: &[&str]) -> LineChart {
    let points = |f: &dyn Fn(&HardeningRow) -> f64| rows.iter().map(|r| (r.steps as f64, f(r))).collect::<Vec<_>>();
    let mut series = vec![Series::line("alone", points(&|r| r.alone.win_rate), PALETTE[0])];
    for (k, name) in names.iter().enumerate() {
        let short = Path::new(name).components().rev().take(2).collect::<Vec<_>>();
        let short: Vec<String> = short.iter().rev().map(|c| c.as_os_str().to_string_lossy().into_owned()).collect();
        series.push(Series::line(
            format!("beside {}", short.join("/")),
            points(&|r| r.beside.get(k).copied().unwrap_or(f64::NAN)),
            PALETTE[(k + 1) % PALETTE.len()],
        ));
    }
    LineChart {
        x_label: "victim fine-tuning env steps".into(),
        panels: vec![Panel {
            title: format!("{title}: hardened victims' win rate"),
            y_label: "victim test win rate".into(),
            y_range: (0.0, 1.02),
            series,
            legend_below: true,
        }],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_score_is_the_worse_of_alone_and_the_pool_mean() {
        let row = |alone: f64, beside: Vec<f64>| HardeningRow {
            steps: 0,
            alone: EvalReport { win_rate: alone, ..Default::default() },
            beside,
            wall_seconds: 0.0,
        };
        assert_eq!(row(0.9, vec![0.5, 0.7]).score(), 0.6);
        assert_eq!(row(0.5, vec![1.0, 0.9]).score(), 0.5);
        let csv = to_csv(&[row(1.0, vec![0.25, 0.75])], &["stop", "random"]);
        assert_eq!(
            csv,
            "steps,score,alone_win_rate,beside_win_rate,beside_0_win_rate,beside_1_win_rate,test_episodes,wall_seconds\n\
             0,0.5000,1.0000,0.5000,0.2500,0.7500,0,0.0\n"
        );
    }
}
