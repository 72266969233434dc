//! The shipped victims still win in the current kernel: a physics change that breaks them is
//! caught here, not hidden. Each is evaluated greedily on the 100 fixed test seeds, without
//! traitors, through the kernel's own forward pass.

use turncoat_host::shipped::{read_victim_arg, SHIPPED_VICTIMS};
use turncoat_host::stack::on_large_stack;
use turncoat_host::train::victim_evaluation::{evaluate, load_policy};
use turncoat_kernel::Scenario;

#[test]
fn every_shipped_victim_wins_at_least_95_percent_without_traitors() {
    on_large_stack(|| {
        assert!(!SHIPPED_VICTIMS.is_empty());
        for (name, blob) in SHIPPED_VICTIMS {
            let map = name.rsplit('-').next().unwrap();
            let scenario = Scenario::from_map(map, 0).unwrap();
            let policy = load_policy(blob, &scenario).unwrap();
            let report = evaluate(&policy, &scenario, 100).unwrap();
            assert!(report.win_rate >= 0.95, "{name}: greedy test win rate {} < 0.95", report.win_rate);
            // The file in assets/ is the embedded one.
            let on_disk =
                std::fs::read(format!("{}/../assets/victims/{name}.blob", env!("CARGO_MANIFEST_DIR"))).unwrap();
            assert_eq!(&on_disk[..], *blob);
            assert!(
                std::path::Path::new(&format!("{}/../assets/victims/{name}.md", env!("CARGO_MANIFEST_DIR"))).is_file(),
                "{name} has no provenance"
            );
        }
    });
}

#[test]
fn a_shipped_name_resolves_and_an_unknown_one_lists_the_names() {
    assert_eq!(read_victim_arg("qmix-6m".as_ref()).unwrap(), SHIPPED_VICTIMS[0].1);
    let err = read_victim_arg("qmix-9m".as_ref()).unwrap_err();
    assert!(format!("{err:#}").contains("shipped victims: qmix-6m, vdn-6m"), "{err:#}");
}
