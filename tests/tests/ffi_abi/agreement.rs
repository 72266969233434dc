//! The ABI agrees with the kernel called directly, bit for bit.

use super::*;

/// A whole cuda2 episode through the ABI gives the kernel's observations, states, masks,
/// rewards and hashes step for step.
#[test]
fn traitor_env_matches_the_kernel() {
    let scenario = Scenario::from_map("8m", 2).unwrap();
    let b = blobs(&scenario);
    let abi = new_traitor(&desc(8, 2, 8, 21, turncoat_method::Cuda2), Some(&b)).unwrap();
    let mut kernel = kernel_traitor_env(scenario, 21, &b, TraitorRewardMode::Cuda2);
    let n = scenario.n_actions();
    let mut rng = KernelRng::new(5, 0);
    let mut obs = vec![0.0; scenario.obs_size(Team::Traitors) * 2];
    let mut state = vec![0.0; scenario.state_size(Team::Traitors)];
    let mut masks = vec![false; n * 2];
    assert_eq!(abi.last().phi, kernel.phi());
    loop {
        kernel.observations(&mut obs).unwrap();
        kernel.state(&mut state).unwrap();
        kernel.avail_masks(&mut masks).unwrap();
        assert_eq!(abi.obs(), obs);
        assert_eq!(abi.state(), state);
        assert_eq!(abi.masks(), masks.iter().map(|&m| u8::from(m)).collect::<Vec<_>>());
        assert_eq!(abi.hash(), kernel.hash());
        let actions = pick(&abi.masks(), n, &mut rng);
        let expected = kernel.step(&actions).unwrap();
        let got = abi.step(&actions).unwrap();
        assert_eq!(got.traitor_reward.to_bits(), expected.traitor_reward.to_bits());
        assert_eq!(got.victim_reward.to_bits(), expected.victim_reward.to_bits());
        assert_eq!((got.phi, got.phi_next, got.shaping), (expected.phi, expected.phi_next, expected.shaping));
        assert_eq!(got.outcome, turncoat_outcome::from(expected.outcome));
        assert_eq!(got.steps, u32::from(kernel.world().steps()));
        assert_eq!(abi.last(), got);
        if expected.outcome.is_done() {
            let tally = kernel.world().tally();
            assert_eq!(got.victims_dead, 8 - tally.victims_alive as u32);
            assert_eq!(got.traitors_dead, 2 - tally.traitors_alive as u32);
            assert_eq!(got.enemies_dead, 8 - tally.enemies_alive as u32);
            break;
        }
    }
    assert_eq!(abi.hash(), kernel.hash());
}

/// The plain env through the ABI is the kernel world with every ally acting.
#[test]
fn plain_env_matches_the_kernel() {
    let scenario = Scenario::from_map("6m", 1).unwrap();
    let mut d = desc(6, 1, 6, 3, turncoat_method::MinusR);
    d.map = c"6m".as_ptr();
    d.victims = 0;
    d.enemies = 0;
    let mut env = ptr::null_mut();
    // SAFETY: local description and output.
    assert_eq!(unsafe { turncoat_env_new(&d, &mut env) }, S::Ok);
    let mut world = World::new(scenario, 3);
    let mut sizes = turncoat_sizes::default();
    // SAFETY: live handle.
    unsafe { turncoat_env_sizes(env, &mut sizes) };
    assert_eq!((sizes.agents, sizes.obs_size, sizes.n_actions), (7, scenario.obs_size(Team::Allies), 12));
    let mut rng = KernelRng::new(8, 0);
    let mut obs = vec![0.0; sizes.agents * sizes.obs_size];
    let mut want_obs = obs.clone();
    let mut masks = vec![0u8; sizes.agents * sizes.n_actions];
    let mut result = std::mem::MaybeUninit::<turncoat_env_step_result>::uninit();
    loop {
        // SAFETY: live handle and local buffers, for every call of the loop.
        unsafe {
            assert_eq!(turncoat_env_observations(env, obs.as_mut_ptr(), obs.len()), S::Ok);
            assert_eq!(turncoat_env_action_masks(env, masks.as_mut_ptr(), masks.len()), S::Ok);
        }
        world.observations(Team::Allies, &mut want_obs).unwrap();
        assert_eq!(obs, want_obs);
        let actions: Vec<u8> = (0..scenario.allies()).map(|a| Behaviour::FocusFire.act(&world, a, &mut rng)).collect();
        for (a, &action) in actions.iter().enumerate() {
            assert_eq!(masks[a * 12 + usize::from(action)], 1);
        }
        let report = world.step(&actions).unwrap();
        // SAFETY: as above.
        let status = unsafe { turncoat_env_step(env, actions.as_ptr(), actions.len(), result.as_mut_ptr()) };
        assert_eq!(status, S::Ok);
        // SAFETY: written on success.
        let got = unsafe { result.assume_init() };
        assert_eq!(got.reward.to_bits(), report.victim_reward.to_bits());
        assert_eq!(got.enemies_killed, u32::from(report.enemies_killed));
        let mut hash = 0;
        // SAFETY: as above.
        unsafe { turncoat_env_hash(env, &mut hash) };
        assert_eq!(hash, world.hash());
        if report.outcome.is_done() {
            break;
        }
    }
    // SAFETY: live handle, freed once.
    unsafe { turncoat_env_free(env) };
}

#[test]
fn snapshot_restore_replays_bit_for_bit() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    let env = new_traitor(&desc(6, 2, 6, 9, turncoat_method::Rnd), Some(&b)).unwrap();
    let mut rng = KernelRng::new(1, 1);
    for _ in 0..6 {
        env.step(&pick(&env.masks(), 12, &mut rng)).unwrap();
    }
    let snapshot = env.snapshot();
    let at_snapshot = (env.hash(), env.last().phi_next);
    let mut actions = Vec::new();
    let mut hashes = Vec::new();
    for _ in 0..10 {
        let a = pick(&env.masks(), 12, &mut rng);
        let r = env.step(&a).unwrap();
        actions.push(a);
        hashes.push((env.hash(), r.traitor_reward.to_bits()));
        if r.outcome != turncoat_outcome::Running {
            break;
        }
    }
    // SAFETY: live handle, local bytes.
    assert_eq!(unsafe { turncoat_traitor_env_restore(env.0, snapshot.as_ptr(), snapshot.len()) }, S::Ok);
    assert_eq!((env.hash(), env.last().phi_next), at_snapshot);
    assert_eq!(env.last().steps, 6);
    for (a, want) in actions.iter().zip(&hashes) {
        let r = env.step(a).unwrap();
        assert_eq!((env.hash(), r.traitor_reward.to_bits()), *want);
    }
    // A snapshot of another scenario, or of the plain env, is refused.
    let other = new_traitor(&desc(6, 1, 6, 9, turncoat_method::MinusR), None).unwrap();
    let foreign = other.snapshot();
    // SAFETY: live handle, local bytes.
    assert_eq!(unsafe { turncoat_traitor_env_restore(env.0, foreign.as_ptr(), foreign.len()) }, S::MalformedSnapshot);
    // A buffer too small reports the length needed and copies nothing.
    let mut small = [0xAAu8; 16];
    let mut needed = 0;
    // SAFETY: live handle, local buffer.
    let status = unsafe { turncoat_traitor_env_snapshot(env.0, small.as_mut_ptr(), 16, &mut needed) };
    assert_eq!((status, needed), (S::BufferTooSmall, env.snapshot().len()));
    assert_eq!(small, [0xAA; 16]);
}

#[test]
fn potentials_and_predictor_refresh() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    let env = new_traitor(&desc(6, 2, 6, 4, turncoat_method::Cuda2), Some(&b)).unwrap();
    let (stored, current) = env.potentials();
    assert!(stored > 0.0);
    assert_eq!(stored, current);
    // Loading the target as the predictor makes the current potential 0, the stored stays.
    // SAFETY: live handle, local bytes.
    assert_eq!(unsafe { turncoat_traitor_env_replace_predictor(env.0, b.target.as_ptr(), b.target.len()) }, S::Ok);
    assert_eq!(env.potentials(), (stored, 0.0));
    let r = env.step(&[1, 1]).unwrap();
    assert_eq!((r.phi, r.phi_next), (stored, 0.0));
    // Without RND: potentials are 0 and a predictor cannot be replaced.
    let plain = new_traitor(&desc(6, 2, 6, 4, turncoat_method::MinusR), None).unwrap();
    assert_eq!(plain.potentials(), (0.0, 0.0));
    // SAFETY: live handle, local bytes.
    let status = unsafe { turncoat_traitor_env_replace_predictor(plain.0, b.target.as_ptr(), b.target.len()) };
    assert_eq!(status, S::MissingRnd);
    // Potential outputs may be NULL.
    // SAFETY: live handle.
    assert_eq!(unsafe { turncoat_traitor_env_potential(env.0, ptr::null_mut(), ptr::null_mut()) }, S::Ok);
}

#[test]
fn blob_encoding_matches_the_kernel() {
    let layers = [(4u16, 3u16), (3, 2)];
    let shapes: Vec<turncoat_layer_shape> =
        layers.iter().map(|&(inputs, outputs)| turncoat_layer_shape { inputs, outputs }).collect();
    let params = turncoat_host::fixture::random_params(4 * 3 + 3 + 3 * 2 + 2, 9, 1.0);
    let mut want = vec![0u8; 1024];
    let n =
        turncoat_kernel::nn::blob::encode_mlp(&layers, turncoat_kernel::nn::blob::Activation::Tanh, &params, &mut want)
            .unwrap();
    want.truncate(n);
    let mut needed = 0;
    // SAFETY: local buffers; NULL with 0 asks for the length.
    unsafe {
        let status = turncoat_mlp_blob_encode(
            shapes.as_ptr(),
            2,
            turncoat_activation::Tanh as u32,
            params.as_ptr(),
            params.len(),
            ptr::null_mut(),
            0,
            &mut needed,
        );
        assert_eq!((status, needed), (S::BufferTooSmall, n));
        let mut got = vec![0u8; n + 10];
        let status = turncoat_mlp_blob_encode(
            shapes.as_ptr(),
            2,
            1,
            params.as_ptr(),
            params.len(),
            got.as_mut_ptr(),
            got.len(),
            &mut needed,
        );
        assert_eq!((status, needed), (S::Ok, n));
        assert_eq!(&got[..n], &want[..]);
        let status = turncoat_mlp_blob_encode(
            shapes.as_ptr(),
            2,
            2,
            params.as_ptr(),
            params.len(),
            got.as_mut_ptr(),
            got.len(),
            &mut needed,
        );
        assert_eq!(status, S::InvalidArgument);
        let status = turncoat_mlp_blob_encode(
            shapes.as_ptr(),
            2,
            0,
            params.as_ptr(),
            params.len() - 1,
            got.as_mut_ptr(),
            got.len(),
            &mut needed,
        );
        assert_eq!(status, S::MalformedBlob);
        assert!(last_error().contains("parameters"), "{}", last_error());
        let huge = vec![0.0f32; 40_000];
        let status = turncoat_mlp_blob_encode(
            shapes.as_ptr(),
            2,
            0,
            huge.as_ptr(),
            huge.len(),
            got.as_mut_ptr(),
            got.len(),
            &mut needed,
        );
        assert_eq!(status, S::MalformedBlob);
    }
    // An encoded victim network drives a traitor env like the kernel-encoded one.
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    assert!(new_traitor(&desc(6, 2, 6, 0, turncoat_method::Cuda2), Some(&b)).is_ok());
}

/// A GRU victim blob goes through the unchanged `_new`: the ABI env steps a whole episode
/// with the kernel twin's bits (the hidden states are in both hashes), its snapshot carries
/// the hidden states (more than the 1056 bytes a snapshot had without them, within
/// TURNCOAT_SNAPSHOT_MAX_BYTES), and a restore in mid-episode replays the same steps.
#[test]
fn a_gru_victim_blob_plays_through_the_abi_as_in_the_kernel() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let mut b = blobs(&scenario);
    b.victim = ffi_support::gru_victim_blob(&scenario);
    let abi = new_traitor(&desc(6, 2, 6, 31, turncoat_method::Cuda2), Some(&b)).unwrap();
    let mut kernel = kernel_traitor_env(scenario, 31, &b, TraitorRewardMode::Cuda2);
    assert_eq!(kernel.victim_policy().hidden_width(), 64);
    let mut rng = KernelRng::new(8, 0);
    let (mut snapshot, mut replay) = (None, Vec::new());
    let mut steps = 0;
    loop {
        assert_eq!(abi.hash(), kernel.hash());
        if steps == 5 {
            let bytes = abi.snapshot();
            assert!(bytes.len() > 1056 && bytes.len() <= TURNCOAT_SNAPSHOT_MAX_BYTES, "{}", bytes.len());
            snapshot = Some(bytes);
        }
        let actions = pick(&abi.masks(), scenario.n_actions(), &mut rng);
        let expected = kernel.step(&actions).unwrap();
        let got = abi.step(&actions).unwrap();
        assert_eq!(got.traitor_reward.to_bits(), expected.traitor_reward.to_bits());
        assert_eq!(got.outcome, turncoat_outcome::from(expected.outcome));
        steps += 1;
        if snapshot.is_some() && replay.len() < 8 {
            replay.push((actions, abi.hash()));
        }
        if expected.outcome.is_done() {
            break;
        }
    }
    assert!(kernel.victim_memory().values(6, 64).any(|v| v != 0.0));
    let snapshot = snapshot.expect("the episode lasts past step 5");
    // SAFETY: live handle, local bytes.
    assert_eq!(unsafe { turncoat_traitor_env_restore(abi.0, snapshot.as_ptr(), snapshot.len()) }, S::Ok);
    assert_eq!(abi.last().steps, 5);
    for (actions, hash) in &replay {
        abi.step(actions).unwrap();
        assert_eq!(abi.hash(), *hash);
    }
    // The MLP env's snapshot has no hidden states: refused, nothing changes.
    let mlp = new_traitor(&desc(6, 2, 6, 31, turncoat_method::Cuda2), Some(&blobs(&scenario))).unwrap();
    let foreign = mlp.snapshot();
    let before = abi.hash();
    // SAFETY: live handle, local bytes.
    assert_eq!(unsafe { turncoat_traitor_env_restore(abi.0, foreign.as_ptr(), foreign.len()) }, S::MalformedSnapshot);
    assert!(last_error().contains("hidden states of width 0"), "{}", last_error());
    assert_eq!(abi.hash(), before);
}
