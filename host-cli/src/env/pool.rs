//! The traitors victims train beside when they are hardened: a pool of frozen traitor policies (`stop`,
//! `random`, learned blobs), one drawn per training episode from the episode's seed.

use std::sync::Arc;

use anyhow::{ensure, Result};
use turncoat_kernel::rng::KernelRng;
use turncoat_kernel::tmdp::policy::AgentPolicy;
use turncoat_kernel::Scenario;

use crate::play::traitor_policy_arg;

/// Generator stream of the draw of an episode's pool member.
const POOL_STREAM: u64 = 46;

/// One frozen traitor policy of the pool, with the name it was given by (`stop`, `random`,
/// or a blob's path).
#[derive(Clone, Debug)]
pub struct PoolMember {
    pub name: String,
    pub policy: Arc<AgentPolicy>,
}

/// The pool: at least one member, shared by every training environment.
#[derive(Clone, Debug)]
pub struct TraitorPool {
    members: Arc<[PoolMember]>,
}

impl TraitorPool {
    /// The pool of `args` (each `stop`, `random` or a traitor blob), checked against
    /// `scenario`'s traitors.
    pub fn parse(args: &[String], scenario: &Scenario) -> Result<Self> {
        ensure!(!args.is_empty(), "the traitor pool is empty: name at least one --beside stop|random|FILE");
        let members = args
            .iter()
            .map(|arg| Ok(PoolMember { name: arg.clone(), policy: Arc::from(traitor_policy_arg(arg, scenario)?) }))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self { members: members.into() })
    }

    pub fn members(&self) -> &[PoolMember] {
        &self.members
    }

    /// Which member plays the traitors of the episode reset with `seed`: uniform over the
    /// pool, from the seed alone (so a resumed or re-run episode faces the same traitors).
    pub fn draw(&self, seed: u64) -> usize {
        KernelRng::new(seed, POOL_STREAM).below(self.members.len() as u32) as usize
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_member_is_drawn_about_equally_and_by_the_seed_alone() {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        let pool = TraitorPool::parse(&["stop".into(), "random".into(), "stop".into()], &scenario).unwrap();
        let mut counts = [0u32; 3];
        for seed in 0..3000u64 {
            let k = pool.draw(seed);
            assert_eq!(k, pool.draw(seed), "the same seed draws the same member");
            counts[k] += 1;
        }
        // 1000 expected each; 5 sigma of a binomial(3000, 1/3) is ~130.
        assert!(counts.iter().all(|&c| (870..=1130).contains(&c)), "{counts:?}");
    }

    #[test]
    fn an_empty_pool_and_a_bad_member_are_refused() {
        let scenario = Scenario::from_map("6m", 2).unwrap();
        assert!(TraitorPool::parse(&[], &scenario).unwrap_err().to_string().contains("empty"));
        let e = TraitorPool::parse(&["/no/such/traitor.blob".into()], &scenario).unwrap_err();
        assert!(format!("{e:#}").contains("/no/such/traitor.blob"), "{e:#}");
    }
}
