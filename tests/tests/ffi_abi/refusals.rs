//! Every misuse is refused with its status, and a refused call changes nothing.

use super::*;

/// Every refused call leaves the environment exactly as it was: its snapshot bytes (hence
/// its hash), its last record and its potentials, at many points of several episodes.
#[test]
fn refused_calls_change_nothing() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    for seed in 0..4u64 {
        let env = new_traitor(&desc(6, 2, 6, seed, turncoat_method::Cuda2), Some(&b)).unwrap();
        let sizes = env.sizes();
        let mut rng = KernelRng::new(seed, 3);
        loop {
            let before = (env.snapshot(), env.last(), env.potentials());
            let masks = env.masks();
            let good = pick(&masks, sizes.n_actions, &mut rng);
            // A forbidden action for each traitor in turn, and every out-of-range number.
            for agent in 0..2 {
                let row = &masks[agent * sizes.n_actions..][..sizes.n_actions];
                for action in (0..sizes.n_actions).filter(|&a| row[a] == 0) {
                    let mut bad = good.clone();
                    bad[agent] = action as u8;
                    assert_eq!(env.step(&bad), Err(S::InvalidAction));
                }
                for action in [sizes.n_actions as u8, 22, 255] {
                    let mut bad = good.clone();
                    bad[agent] = action;
                    assert_eq!(env.step(&bad), Err(S::InvalidAction));
                }
            }
            assert_eq!(env.step(&good[..1]), Err(S::WrongLength));
            assert_eq!(env.step(&[good[0], good[1], 1]), Err(S::WrongLength));
            // SAFETY: live handle; the buffers are local (or NULL on purpose).
            unsafe {
                assert_eq!(turncoat_traitor_env_step(env.0, ptr::null(), 2, ptr::null_mut()), S::NullParameter);
                let mut small = [0.0f32; 8];
                assert_eq!(turncoat_traitor_env_observations(env.0, small.as_mut_ptr(), 8), S::BufferTooSmall);
                assert_eq!(turncoat_traitor_env_state(env.0, small.as_mut_ptr(), 8), S::BufferTooSmall);
                let mut small_masks = [0u8; 3];
                assert_eq!(turncoat_traitor_env_action_masks(env.0, small_masks.as_mut_ptr(), 3), S::BufferTooSmall);
                let garbage = [7u8; 40];
                assert_eq!(turncoat_traitor_env_restore(env.0, garbage.as_ptr(), 40), S::MalformedSnapshot);
                assert_eq!(turncoat_traitor_env_replace_predictor(env.0, garbage.as_ptr(), 40), S::MalformedBlob);
                assert_eq!(
                    turncoat_traitor_env_replace_predictor(env.0, b.victim.as_ptr(), b.victim.len()),
                    S::BlobMismatch
                );
                let snapshot = &before.0;
                for cut in [0, 1, snapshot.len() / 2, snapshot.len() - 1] {
                    assert_eq!(turncoat_traitor_env_restore(env.0, snapshot.as_ptr(), cut), S::MalformedSnapshot);
                }
            }
            assert_eq!((env.snapshot(), env.last(), env.potentials()), before);
            if env.step(&good).unwrap().outcome != turncoat_outcome::Running {
                break;
            }
        }
        let before = env.snapshot();
        assert_eq!(env.step(&[0, 0]), Err(S::EpisodeOver));
        assert!(last_error().contains("episode is over"), "{}", last_error());
        assert_eq!(env.snapshot(), before);
    }
}

/// `_new` checks the scenario description: each case is a description and the status it
/// gets.
#[test]
fn scenario_descriptions_are_checked() {
    let ok = desc(6, 2, 6, 0, turncoat_method::MinusR);
    assert!(new_traitor(&ok, None).is_ok());
    let minus_r = turncoat_method::MinusR;
    let cases: Vec<(turncoat_scenario, S)> = vec![
        (desc(6, 0, 6, 0, minus_r), S::InvalidScenario),
        (desc(6, 4, 6, 0, minus_r), S::InvalidScenario),
        (desc(0, 2, 6, 0, minus_r), S::InvalidScenario),
        (desc(6, 2, 17, 0, minus_r), S::InvalidScenario),
        (turncoat_scenario { method: 3, ..ok }, S::InvalidScenario),
        (turncoat_scenario { beta: -1.0, ..ok }, S::InvalidScenario),
        (turncoat_scenario { gamma: 0.0, ..ok }, S::InvalidScenario),
        (turncoat_scenario { gamma: f32::NAN, ..ok }, S::InvalidScenario),
        (turncoat_scenario { victim_behaviour: 3, ..ok }, S::InvalidScenario),
        (turncoat_scenario { map: c"8m".as_ptr(), ..ok }, S::InvalidScenario),
        (turncoat_scenario { map: c"3s5z".as_ptr(), ..ok }, S::InvalidScenario),
        (turncoat_scenario { map: c"6m".as_ptr(), victims: 0, enemies: 0, ..ok }, S::Ok),
        (turncoat_scenario { map: c"8m".as_ptr(), victims: 8, enemies: 0, ..ok }, S::Ok),
        (desc(6, 2, 6, 0, turncoat_method::Cuda2), S::MissingRnd),
        (desc(6, 2, 6, 0, turncoat_method::Rnd), S::MissingRnd),
    ];
    for (d, want) in cases {
        assert_eq!(new_traitor(&d, None).err().unwrap_or(S::Ok), want, "{d:?}");
        if want != S::Ok {
            assert!(!last_error().is_empty());
        }
    }
    // A map name without a NUL in its first 16 bytes is refused, not scanned on.
    let long = [b'6' as c_char; 64];
    let d = turncoat_scenario { map: long.as_ptr(), ..ok };
    assert_eq!(new_traitor(&d, None).err(), Some(S::InvalidScenario));
    assert!(last_error().contains("NUL"), "{}", last_error());
}

/// `_new` refuses blob arguments that do not fit: each case is one call, with the
/// description `(pointer, length)` of the victim blob, the RND target and the predictor.
#[test]
fn blob_arguments_are_checked() {
    let scenario = Scenario::from_map("6m", 2).unwrap();
    let b = blobs(&scenario);
    let ok = desc(6, 2, 6, 0, turncoat_method::MinusR);
    let other = ffi_support::victim_blob(&Scenario::from_map("8m", 2).unwrap());
    let mut corrupt = b.victim.clone();
    corrupt[0] = b'X';
    let small = ffi_support::rnd_blobs(3);
    let none: (*const u8, usize) = (ptr::null(), 0);
    let bytes = |blob: &[u8]| (blob.as_ptr(), blob.len());
    type Blob = (*const u8, usize);
    let cases: [(&str, *const turncoat_scenario, Blob, Blob, Blob, S); 6] = [
        ("one RND blob alone", &ok, none, bytes(&b.target), none, S::InvalidArgument),
        ("a victim blob of another scenario", &ok, bytes(&other), none, none, S::BlobMismatch),
        ("a corrupt victim blob", &ok, bytes(&corrupt), none, none, S::MalformedBlob),
        ("a NULL victim blob of length 5", &ok, (ptr::null(), 5), none, none, S::NullParameter),
        ("a NULL description", ptr::null(), none, none, none, S::NullParameter),
        ("RND blobs of 3 victims", &ok, none, bytes(&small.0), bytes(&small.1), S::BlobMismatch),
    ];
    for (what, scenario, victim, target, predictor, want) in cases {
        let mut out = ptr::null_mut();
        // SAFETY: every pointer is NULL or live for the call, each with its length (but the
        // NULL of length 5, which the call refuses).
        let status = unsafe {
            turncoat_traitor_env_new(
                scenario,
                victim.0,
                victim.1,
                target.0,
                target.1,
                predictor.0,
                predictor.1,
                &mut out,
            )
        };
        assert_eq!(status, want, "{what}");
        assert!(out.is_null(), "{what}: a failed _new sets *out to NULL");
    }
}

#[test]
fn pointer_checks() {
    let env = new_traitor(&desc(6, 2, 6, 0, turncoat_method::MinusR), None).unwrap();
    let mut buf = vec![0.0f32; 200];
    // A misaligned float buffer.
    let misaligned = (buf.as_mut_ptr() as usize + 1) as *mut f32;
    // SAFETY: the call checks alignment before writing; the handle is live.
    unsafe {
        assert_eq!(turncoat_traitor_env_observations(env.0, misaligned, 150), S::InvalidArgument);
        assert_eq!(turncoat_traitor_env_observations(ptr::null(), buf.as_mut_ptr(), 200), S::NullParameter);
        assert_eq!(turncoat_traitor_env_observations(env.0, ptr::null_mut(), 200), S::NullParameter);
        assert_eq!(turncoat_traitor_env_observations(env.0, ptr::null_mut(), 0), S::BufferTooSmall);
        // A longer buffer is fine; the tail is untouched.
        buf.fill(-7.0);
        assert_eq!(turncoat_traitor_env_observations(env.0, buf.as_mut_ptr(), 200), S::Ok);
        assert!(buf[140..].iter().all(|&x| x == -7.0));
        assert_eq!(turncoat_traitor_env_reset(ptr::null_mut(), 1), S::NullParameter);
        assert_eq!(turncoat_traitor_env_last_step(env.0, ptr::null_mut()), S::NullParameter);
        assert_eq!(turncoat_env_hash(ptr::null(), ptr::null_mut()), S::NullParameter);
        turncoat_env_free(ptr::null_mut());
        turncoat_traitor_env_free(ptr::null_mut());
    }
    assert_eq!(last_error(), "env is NULL");
}

#[test]
fn last_error_is_per_thread_and_cleared_by_success() {
    let env = new_traitor(&desc(6, 2, 6, 0, turncoat_method::MinusR), None).unwrap();
    assert_eq!(env.step(&[0, 1]), Err(S::InvalidAction));
    let message = last_error();
    assert_eq!(message, "agent 0: action 0 is not available");
    std::thread::spawn(|| assert_eq!(last_error(), "")).join().unwrap();
    // Length query, truncation, and the message survives being read.
    let mut n = 0;
    // SAFETY: NULL with length 0 is an empty buffer.
    assert_eq!(unsafe { turncoat_last_error_message(ptr::null_mut(), 0, &mut n) }, S::BufferTooSmall);
    assert_eq!(n, message.len());
    let mut small = [1 as c_char; 6];
    // SAFETY: local buffer; `written` may be NULL.
    assert_eq!(unsafe { turncoat_last_error_message(small.as_mut_ptr(), 6, ptr::null_mut()) }, S::BufferTooSmall);
    // SAFETY: NUL-terminated by the call.
    assert_eq!(unsafe { CStr::from_ptr(small.as_ptr()) }.to_str().unwrap(), "agent");
    assert_eq!(last_error(), message);
    env.sizes();
    assert_eq!(last_error(), "");
}
