//! Every capacity of the kernel, in one place.
//!
//! The kernel never allocates: each buffer is sized by one of these constants at compile
//! time, and inputs that would exceed them are rejected with a typed error.

/// Most victims a scenario may have (SMAC's largest marine maps have 10; the design asks 16).
pub const MAX_VICTIMS: usize = 16;
/// Most traitors a scenario may have (the paper studies 1..=3).
pub const MAX_TRAITORS: usize = 3;
/// Most allied units (victims plus traitors).
pub const MAX_ALLIES: usize = MAX_VICTIMS + MAX_TRAITORS;
/// Most scripted enemies.
pub const MAX_ENEMIES: usize = 16;
/// Most units in a world.
pub const MAX_UNITS: usize = MAX_ALLIES + MAX_ENEMIES;

/// Actions with no target: no-op, stop, move N/S/E/W.
pub const N_NON_ATTACK_ACTIONS: usize = 6;
/// Most actions of one unit (SMAC layout: 6 + one attack per enemy).
pub const MAX_ACTIONS: usize = N_NON_ATTACK_ACTIONS + MAX_ENEMIES;

/// Features per enemy in an observation (attackable, distance, x and y offsets, health).
pub const ENEMY_OBS_FEATURES: usize = 5;
/// Features per ally in an observation (visible, distance, x and y offsets, health).
pub const ALLY_OBS_FEATURES: usize = 5;
/// Move-availability features of an observation (one per direction).
pub const MOVE_OBS_FEATURES: usize = 4;
/// Features of the observing unit itself (its health).
pub const OWN_OBS_FEATURES: usize = 1;
/// Features per ally in the global state (health, cooldown, x and y from the map centre).
pub const ALLY_STATE_FEATURES: usize = 4;
/// Features per enemy in the global state (health, x and y from the map centre).
pub const ENEMY_STATE_FEATURES: usize = 3;

/// Largest per-agent observation (a traitor of a full-size scenario sees every other ally).
pub const MAX_OBS: usize =
    MOVE_OBS_FEATURES + ENEMY_OBS_FEATURES * MAX_ENEMIES + ALLY_OBS_FEATURES * (MAX_ALLIES - 1) + OWN_OBS_FEATURES;
/// Largest global state (every unit plus every ally's last action one-hot).
pub const MAX_STATE: usize =
    ALLY_STATE_FEATURES * MAX_ALLIES + ENEMY_STATE_FEATURES * MAX_ENEMIES + MAX_ALLIES * MAX_ACTIONS;

/// Largest input of an agent network: observation plus the agent-id one-hot (EPyMARL's
/// `obs_agent_id`).
pub const MAX_AGENT_NET_INPUT: usize = MAX_OBS + MAX_ALLIES;
/// Widest layer any kernel MLP may have (inputs included).
pub const MAX_LAYER_WIDTH: usize = 256;
/// Most linear layers in one kernel MLP.
pub const MAX_LAYERS: usize = 4;

/// Parameters (weights and biases) an agent MLP may hold: room for the EPyMARL agent shape
/// `MAX_AGENT_NET_INPUT -> 64 -> 64 -> MAX_ACTIONS` (18,070 parameters), rounded up.
pub const AGENT_MLP_PARAMS: usize = 18_432;
/// Parameters an RND network may hold: exactly `2 * MAX_VICTIMS -> 128 -> 128 -> 64`.
pub const RND_MLP_PARAMS: usize =
    (2 * MAX_VICTIMS * 128 + 128) + (128 * 128 + 128) + (128 * RND_EMBEDDING + RND_EMBEDDING);
/// Width of the RND embedding (the paper's output layer).
pub const RND_EMBEDDING: usize = 64;
/// Width of the RND hidden layers (the paper's Fig. "RND architecture").
pub const RND_HIDDEN: usize = 128;
/// RND input: the victims' x and y.
pub const MAX_RND_INPUT: usize = 2 * MAX_VICTIMS;

/// Widest hidden state of an agent GRU (EPyMARL's `hidden_dim`, 64).
pub const MAX_GRU_HIDDEN: usize = 64;
/// Parameters an agent GRU may hold: exactly the largest, `MAX_AGENT_NET_INPUT -> fc1
/// MAX_GRU_HIDDEN -> GRU cell MAX_GRU_HIDDEN -> fc2 MAX_ACTIONS` (fc1 12,480, the cell's two
/// weight matrices and two bias vectors 24,960, fc2 1,430: 38,870 parameters).
pub const AGENT_GRU_PARAMS: usize = (MAX_AGENT_NET_INPUT * MAX_GRU_HIDDEN + MAX_GRU_HIDDEN)
    + 2 * (3 * MAX_GRU_HIDDEN * MAX_GRU_HIDDEN + 3 * MAX_GRU_HIDDEN)
    + (MAX_GRU_HIDDEN * MAX_ACTIONS + MAX_ACTIONS);

/// Most bytes of a serialized weight blob this kernel accepts (header plus f32 data): the
/// larger of an RND network and a full-size agent GRU, plus room for the header.
pub const MAX_BLOB_BYTES: usize =
    4 * if AGENT_GRU_PARAMS > RND_MLP_PARAMS { AGENT_GRU_PARAMS } else { RND_MLP_PARAMS } + 256;

/// Episode limit in env steps (SMAC's 8m `episode_limit`).
pub const EPISODE_LIMIT: u16 = 120;

const _: () =
    assert!(MAX_AGENT_NET_INPUT * 64 + 64 + 64 * 64 + 64 + 64 * MAX_ACTIONS + MAX_ACTIONS <= AGENT_MLP_PARAMS);
const _: () = assert!(MAX_AGENT_NET_INPUT <= MAX_LAYER_WIDTH);
// The GRU runs through the MLP's layer code, whose input lists hold at most
// MAX_LAYER_WIDTH entries, each with the offset of its weight column (input index times the
// layer's width) in 16 bits.
const _: () = assert!(MAX_GRU_HIDDEN <= MAX_LAYER_WIDTH);
const _: () = assert!(MAX_AGENT_NET_INPUT * MAX_GRU_HIDDEN <= 1 << 16);
const _: () = assert!(MAX_GRU_HIDDEN * 3 * MAX_GRU_HIDDEN <= 1 << 16);
const _: () = assert!(MAX_GRU_HIDDEN * MAX_ACTIONS <= 1 << 16);

/// Most bytes of a world snapshot (35 units of at most 19 postcard bytes, plus the header,
/// the generator and the counters), rounded up.
pub const MAX_SNAPSHOT_BYTES: usize = 1024;

/// Most bytes of a traitor-environment snapshot: the world snapshot, the victims' GRU
/// hidden states (`MAX_VICTIMS x MAX_GRU_HIDDEN` floats of 4 bytes), and 64 bytes for the
/// header, the scripted victims' generator, the stored potential and the lengths (at most
/// 36 of them are used). This is the C ABI's `TURNCOAT_SNAPSHOT_MAX_BYTES`.
pub const MAX_TRAITOR_SNAPSHOT_BYTES: usize = MAX_SNAPSHOT_BYTES + 4 * MAX_VICTIMS * MAX_GRU_HIDDEN + 64;
