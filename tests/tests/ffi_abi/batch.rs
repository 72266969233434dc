//! The batched step: it steps like single steps and isolates a failing environment.

use super::*;

#[test]
fn batch_steps_like_singles_and_isolates_failures() {
    let scenario = Scenario::from_map("8m", 2).unwrap();
    let b = blobs(&scenario);
    let make = |k: u64| new_traitor(&desc(8, 2, 8, 40 + k, turncoat_method::Cuda2), Some(&b)).unwrap();
    let batch: Vec<Traitor> = (0..5).map(make).collect();
    let single: Vec<Traitor> = (0..5).map(make).collect();
    let handles: Vec<*mut turncoat_traitor_env> = batch.iter().map(|t| t.0).collect();
    let mut rng = KernelRng::new(2, 2);
    let mut results = vec![turncoat_traitor_step_result::default(); 5];
    let mut statuses = vec![S::Panic; 5];
    let run = |actions: &[u8],
               results: &mut [turncoat_traitor_step_result],
               statuses: &mut [S],
               handles: &[*mut turncoat_traitor_env]| {
        // SAFETY: live distinct handles (unless a test says otherwise), local buffers.
        unsafe {
            turncoat_traitor_env_step_batch(
                handles.as_ptr(),
                handles.len(),
                actions.as_ptr(),
                actions.len(),
                results.as_mut_ptr(),
                results.len(),
                statuses.as_mut_ptr(),
                statuses.len(),
            )
        }
    };
    for _ in 0..10 {
        let actions: Vec<u8> = single.iter().flat_map(|s| pick(&s.masks(), 14, &mut rng)).collect();
        for (k, s) in single.iter().enumerate() {
            s.step(&actions[2 * k..2 * k + 2]).unwrap();
        }
        assert_eq!(run(&actions, &mut results, &mut statuses, &handles), S::Ok);
        for k in 0..5 {
            assert_eq!(statuses[k], S::Ok);
            assert_eq!(batch[k].hash(), single[k].hash());
            assert_eq!(results[k], single[k].last());
        }
    }
    // Env 2 gets a forbidden action: it alone refuses.
    let mut actions: Vec<u8> = batch.iter().flat_map(|s| pick(&s.masks(), 14, &mut rng)).collect();
    actions[4] = 99;
    let kept = (batch[2].snapshot(), batch[2].last());
    let others: Vec<u64> = batch.iter().map(Traitor::hash).collect();
    assert_eq!(run(&actions, &mut results, &mut statuses, &handles), S::InvalidAction);
    assert!(last_error().starts_with("envs[2]: "), "{}", last_error());
    assert_eq!(statuses, [S::Ok, S::Ok, S::InvalidAction, S::Ok, S::Ok]);
    assert_eq!((batch[2].snapshot(), batch[2].last()), kept);
    assert_eq!(results[2], kept.1);
    for k in [0, 1, 3, 4] {
        assert_ne!(batch[k].hash(), others[k]);
    }
    // Refusals of the whole batch step nothing.
    let hashes: Vec<u64> = batch.iter().map(Traitor::hash).collect();
    let actions: Vec<u8> = batch.iter().flat_map(|s| pick(&s.masks(), 14, &mut rng)).collect();
    assert_eq!(run(&actions[..9], &mut results, &mut statuses, &handles), S::WrongLength);
    let twice = [handles[0], handles[1], handles[0], handles[3], handles[4]];
    assert_eq!(run(&actions, &mut results, &mut statuses, &twice), S::InvalidArgument);
    let with_null = [handles[0], handles[1], ptr::null_mut(), handles[3], handles[4]];
    assert_eq!(run(&actions, &mut results, &mut statuses, &with_null), S::NullParameter);
    assert_eq!(run(&actions, &mut results[..4], &mut statuses, &handles), S::BufferTooSmall);
    assert_eq!(run(&actions, &mut results, &mut statuses[..4], &handles), S::BufferTooSmall);
    assert_eq!(batch.iter().map(Traitor::hash).collect::<Vec<_>>(), hashes);
    // An empty batch is fine.
    assert_eq!(run(&[], &mut [], &mut [], &[]), S::Ok);
}
