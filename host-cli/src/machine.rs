//! What this machine is, as results and checkpoints record it.
//!
//! The kernel's arithmetic is exact, so its results do not depend on the machine; the
//! learner's floating-point products (candle's CPU kernels) can: the same run trained on an
//! Intel Xeon VM and on an AMD EPYC VM took other steps from its first update on
//! (docs/DESIGN.md, "Determinism"). A run is bit-reproducible on machines of one CPU model.

/// The CPU's model name (`/proc/cpuinfo`), else the architecture's name.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|text| {
            text.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, model)| model.trim().to_owned())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_owned())
}
