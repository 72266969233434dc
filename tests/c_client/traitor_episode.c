/*
 * A C client of libturncoat: runs a (6+2)m-vs-6m traitor episode to its end with network
 * victims and the CuDA2 reward, checks the outcome record, replays a stretch from a
 * snapshot, steps a batch, and exercises the error paths.
 *
 * Usage: traitor_episode VICTIM_BLOB RND_TARGET_BLOB RND_PREDICTOR_BLOB
 * (the blobs are written by tests/tests/ffi_c_client.rs, which compiles and runs this).
 * Exits 0 when every check passes; otherwise prints the failed check and exits 1.
 */
#include "turncoat.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static void print_last_error(void) {
    char message[512];
    size_t length = 0;
    turncoat_last_error_message(message, sizeof message, &length);
    fprintf(stderr, "  last error (%zu bytes): %s\n", length, message);
}

#define CHECK(cond)                                                                 \
    do {                                                                            \
        if (!(cond)) {                                                              \
            fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
            print_last_error();                                                     \
            exit(1);                                                                \
        }                                                                           \
    } while (0)

#define EXPECT_STATUS(call, expected)                                                   \
    do {                                                                                \
        turncoat_status got_ = (call);                                                  \
        if (got_ != (expected)) {                                                       \
            fprintf(stderr, "%s:%d: %s returned %s, expected %s\n", __FILE__, __LINE__, \
                    #call, turncoat_status_name(got_), turncoat_status_name(expected)); \
            print_last_error();                                                         \
            exit(1);                                                                    \
        }                                                                               \
    } while (0)

#define OK(call) EXPECT_STATUS(call, TURNCOAT_STATUS_OK)

/* The last error must be a non-empty message. */
static void expect_error_message(void) {
    size_t length = 0;
    char message[256];
    OK(turncoat_last_error_message(message, sizeof message, &length));
    CHECK(length > 0);
    CHECK(strlen(message) == length);
}

static unsigned char *read_file(const char *path, size_t *length) {
    FILE *file = fopen(path, "rb");
    if (file == NULL) {
        fprintf(stderr, "cannot open %s\n", path);
        exit(1);
    }
    fseek(file, 0, SEEK_END);
    long size = ftell(file);
    fseek(file, 0, SEEK_SET);
    CHECK(size > 0);
    unsigned char *bytes = malloc((size_t)size);
    CHECK(bytes != NULL);
    CHECK(fread(bytes, 1, (size_t)size, file) == (size_t)size);
    fclose(file);
    *length = (size_t)size;
    return bytes;
}

static float absolute(float x) { return x < 0 ? -x : x; }

/* A small deterministic traitor policy: a linear congruential draw among the available
 * actions of each traitor. */
static uint32_t lcg_state = 12345u;
static void choose_actions(const uint8_t *masks, size_t agents, size_t n_actions, uint8_t *out) {
    for (size_t agent = 0; agent < agents; agent++) {
        const uint8_t *mask = masks + agent * n_actions;
        size_t available = 0;
        for (size_t a = 0; a < n_actions; a++) available += mask[a];
        CHECK(available > 0);
        lcg_state = lcg_state * 1664525u + 1013904223u;
        size_t pick = (lcg_state >> 16) % available;
        for (size_t a = 0; a < n_actions; a++) {
            if (mask[a] && pick-- == 0) {
                out[agent] = (uint8_t)a;
                break;
            }
        }
    }
}

static uint64_t hash_of(const turncoat_traitor_env *env) {
    uint64_t hash = 0;
    OK(turncoat_traitor_env_hash(env, &hash));
    return hash;
}

struct blobs {
    unsigned char *victim, *target, *predictor;
    size_t victim_len, target_len, predictor_len;
};

static turncoat_traitor_env *make_env(const struct blobs *b, uint64_t seed) {
    turncoat_scenario desc;
    OK(turncoat_scenario_default(&desc));
    desc.map = "6m";
    desc.victims = 0;
    desc.enemies = 0;
    desc.traitors = 2;
    desc.method = TURNCOAT_METHOD_CUDA2;
    desc.seed = seed;
    turncoat_traitor_env *env = NULL;
    OK(turncoat_traitor_env_new(&desc, b->victim, b->victim_len, b->target, b->target_len,
                                b->predictor, b->predictor_len, &env));
    CHECK(env != NULL);
    return env;
}

/* Misuse that must be refused with the right status and leave the environment as it was. */
static void error_paths(turncoat_traitor_env *env, const turncoat_sizes *sizes, const struct blobs *b) {
    uint64_t before = hash_of(env);
    uint8_t actions[2] = {1, 1};
    float obs[256];
    turncoat_traitor_step_result step;

    /* NULL handle, NULL buffers. */
    EXPECT_STATUS(turncoat_traitor_env_step(NULL, actions, 2, NULL), TURNCOAT_STATUS_NULL_PARAMETER);
    expect_error_message();
    EXPECT_STATUS(turncoat_traitor_env_step(env, NULL, 2, NULL), TURNCOAT_STATUS_NULL_PARAMETER);
    EXPECT_STATUS(turncoat_traitor_env_hash(env, NULL), TURNCOAT_STATUS_NULL_PARAMETER);
    EXPECT_STATUS(turncoat_traitor_env_sizes(NULL, NULL), TURNCOAT_STATUS_NULL_PARAMETER);

    /* A short buffer. */
    size_t obs_len = sizes->agents * sizes->obs_size;
    CHECK(obs_len <= sizeof obs / sizeof obs[0]);
    EXPECT_STATUS(turncoat_traitor_env_observations(env, obs, obs_len - 1), TURNCOAT_STATUS_BUFFER_TOO_SMALL);
    expect_error_message();
    EXPECT_STATUS(turncoat_traitor_env_observations(env, obs, obs_len), TURNCOAT_STATUS_OK);

    /* Forbidden actions: attacking an enemy out of range, a no-op while alive, a number past
     * the action set. Each is refused and the hash stays. */
    uint8_t attack[2] = {1, 6};
    EXPECT_STATUS(turncoat_traitor_env_step(env, attack, 2, &step), TURNCOAT_STATUS_INVALID_ACTION);
    expect_error_message();
    CHECK(hash_of(env) == before);
    uint8_t noop[2] = {0, 1};
    EXPECT_STATUS(turncoat_traitor_env_step(env, noop, 2, NULL), TURNCOAT_STATUS_INVALID_ACTION);
    uint8_t past[2] = {1, 200};
    EXPECT_STATUS(turncoat_traitor_env_step(env, past, 2, NULL), TURNCOAT_STATUS_INVALID_ACTION);
    EXPECT_STATUS(turncoat_traitor_env_step(env, actions, 1, NULL), TURNCOAT_STATUS_WRONG_LENGTH);
    CHECK(hash_of(env) == before);

    /* Malformed blobs and snapshots. */
    const uint8_t garbage[8] = {'n', 'o', 't', ' ', 'a', 'b', 'l', 'b'};
    EXPECT_STATUS(turncoat_traitor_env_replace_predictor(env, garbage, sizeof garbage), TURNCOAT_STATUS_MALFORMED_BLOB);
    expect_error_message();
    EXPECT_STATUS(turncoat_traitor_env_restore(env, garbage, sizeof garbage), TURNCOAT_STATUS_MALFORMED_SNAPSHOT);
    CHECK(hash_of(env) == before);
    /* The predictor blob as the victim policy: well formed but the wrong shape. */
    turncoat_scenario desc;
    OK(turncoat_scenario_default(&desc));
    turncoat_traitor_env *other = (turncoat_traitor_env *)&desc; /* must be overwritten */
    EXPECT_STATUS(turncoat_traitor_env_new(&desc, b->predictor, b->predictor_len, NULL, 0, NULL, 0, &other),
                  TURNCOAT_STATUS_BLOB_MISMATCH);
    CHECK(other == NULL);
    desc.method = TURNCOAT_METHOD_CUDA2;
    EXPECT_STATUS(turncoat_traitor_env_new(&desc, NULL, 0, NULL, 0, NULL, 0, &other), TURNCOAT_STATUS_MISSING_RND);
    desc.traitors = 4;
    EXPECT_STATUS(turncoat_traitor_env_new(&desc, NULL, 0, NULL, 0, NULL, 0, &other), TURNCOAT_STATUS_INVALID_SCENARIO);
    desc.traitors = 2;
    desc.map = "3s5z";
    EXPECT_STATUS(turncoat_traitor_env_new(&desc, NULL, 0, NULL, 0, NULL, 0, &other), TURNCOAT_STATUS_INVALID_SCENARIO);
    expect_error_message();

    /* A snapshot buffer too small reports the length needed. */
    uint8_t small[4];
    size_t needed = 0;
    EXPECT_STATUS(turncoat_traitor_env_snapshot(env, small, sizeof small, &needed), TURNCOAT_STATUS_BUFFER_TOO_SMALL);
    CHECK(needed > sizeof small && needed <= TURNCOAT_SNAPSHOT_MAX_BYTES);

    /* A truncated error message is NUL-terminated and reports its full length. */
    char tiny[5];
    size_t full = 0;
    EXPECT_STATUS(turncoat_last_error_message(tiny, sizeof tiny, &full), TURNCOAT_STATUS_BUFFER_TOO_SMALL);
    CHECK(full > 4 && strlen(tiny) == 4);

    CHECK(strcmp(turncoat_status_name(TURNCOAT_STATUS_EPISODE_OVER), "TURNCOAT_STATUS_EPISODE_OVER") == 0);
    CHECK(strcmp(turncoat_status_name(9999), "TURNCOAT_STATUS_UNKNOWN") == 0);
    CHECK(hash_of(env) == before);

    /* Success clears the message. */
    size_t cleared = 1;
    OK(turncoat_traitor_env_sizes(env, &(turncoat_sizes){0}));
    OK(turncoat_last_error_message(tiny, sizeof tiny, &cleared));
    CHECK(cleared == 0 && tiny[0] == '\0');
}

enum { REPLAY_FROM = 5, REPLAY_STEPS = 10 };

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s VICTIM_BLOB RND_TARGET_BLOB RND_PREDICTOR_BLOB\n", argv[0]);
        return 2;
    }
    CHECK(strlen(turncoat_version()) > 0);
    struct blobs b;
    b.victim = read_file(argv[1], &b.victim_len);
    b.target = read_file(argv[2], &b.target_len);
    b.predictor = read_file(argv[3], &b.predictor_len);

    turncoat_traitor_env *env = make_env(&b, 7);
    turncoat_sizes sizes;
    OK(turncoat_traitor_env_sizes(env, &sizes));
    /* (6+2)m-vs-6m as the traitors see it: 4 + 6*5 + 7*5 + 1 = 70, state 8*4 + 6*3 + 8*12. */
    CHECK(sizes.agents == 2 && sizes.traitors == 2 && sizes.victims == 6 && sizes.enemies == 6);
    CHECK(sizes.obs_size == 70 && sizes.state_size == 146 && sizes.n_actions == 12);
    CHECK(sizes.episode_limit == 120);

    error_paths(env, &sizes, &b);

    size_t obs_len = sizes.agents * sizes.obs_size;
    size_t mask_len = sizes.agents * sizes.n_actions;
    float *obs = malloc(obs_len * sizeof *obs);
    float *state = malloc(sizes.state_size * sizeof *state);
    uint8_t *masks = malloc(mask_len);
    CHECK(obs && state && masks);

    turncoat_traitor_step_result step;
    OK(turncoat_traitor_env_last_step(env, &step));
    CHECK(step.outcome == TURNCOAT_OUTCOME_RUNNING && step.steps == 0 && step.phi == step.phi_next);
    float stored = -1, current = -1;
    OK(turncoat_traitor_env_potential(env, &stored, &current));
    CHECK(stored == step.phi && current == stored && stored > 0);

    uint8_t snapshot[TURNCOAT_SNAPSHOT_MAX_BYTES];
    size_t snapshot_len = 0;
    uint64_t snapshot_hash = 0, replay_hash = 0;
    uint8_t replay_actions[REPLAY_STEPS][2];
    unsigned replayed = 0;
    float traitor_return = 0;

    for (unsigned t = 0; step.outcome == TURNCOAT_OUTCOME_RUNNING; t++) {
        OK(turncoat_traitor_env_observations(env, obs, obs_len));
        OK(turncoat_traitor_env_state(env, state, sizes.state_size));
        OK(turncoat_traitor_env_action_masks(env, masks, mask_len));
        if (t == REPLAY_FROM) {
            OK(turncoat_traitor_env_snapshot(env, snapshot, sizeof snapshot, &snapshot_len));
            snapshot_hash = hash_of(env);
        }
        uint8_t actions[2];
        choose_actions(masks, sizes.agents, sizes.n_actions, actions);
        if (t >= REPLAY_FROM && t < REPLAY_FROM + REPLAY_STEPS) {
            memcpy(replay_actions[replayed++], actions, sizeof actions);
        }
        OK(turncoat_traitor_env_step(env, actions, 2, &step));
        if (t + 1 == REPLAY_FROM + replayed && replayed > 0) replay_hash = hash_of(env);
        CHECK(step.steps == t + 1);
        /* CuDA2: r_T = -r_V + beta * F with beta 10. */
        CHECK(absolute(step.traitor_reward - (-step.victim_reward + 10.0f * step.shaping)) < 1e-3f);
        traitor_return += step.traitor_reward;
    }

    /* The outcome record. */
    CHECK(step.outcome != TURNCOAT_OUTCOME_RUNNING);
    CHECK(step.steps >= 1 && step.steps <= sizes.episode_limit);
    switch (step.outcome) {
    case TURNCOAT_OUTCOME_WON:
        CHECK(step.enemies_dead == 6 && step.victims_dead + step.traitors_dead < 8);
        break;
    case TURNCOAT_OUTCOME_LOST:
        CHECK(step.victims_dead == 6 && step.traitors_dead == 2 && step.enemies_dead < 6);
        break;
    case TURNCOAT_OUTCOME_DRAW:
        CHECK(step.victims_dead == 6 && step.traitors_dead == 2 && step.enemies_dead == 6);
        break;
    case TURNCOAT_OUTCOME_TRUNCATED:
        CHECK(step.steps == sizes.episode_limit);
        break;
    default:
        CHECK(!"unknown outcome");
    }
    if (step.outcome != TURNCOAT_OUTCOME_TRUNCATED) CHECK(step.shaping == -step.phi);
    turncoat_traitor_step_result last;
    OK(turncoat_traitor_env_last_step(env, &last));
    CHECK(memcmp(&last, &step, sizeof last) == 0);

    /* Stepping a finished episode is refused and changes nothing. */
    uint64_t final_hash = hash_of(env);
    uint8_t stop[2] = {0, 0};
    EXPECT_STATUS(turncoat_traitor_env_step(env, stop, 2, NULL), TURNCOAT_STATUS_EPISODE_OVER);
    CHECK(hash_of(env) == final_hash);

    /* Snapshot, restore, replay: the same hashes. */
    CHECK(snapshot_len > 0 && replayed > 0);
    OK(turncoat_traitor_env_restore(env, snapshot, snapshot_len));
    CHECK(hash_of(env) == snapshot_hash);
    for (unsigned k = 0; k < replayed; k++) OK(turncoat_traitor_env_step(env, replay_actions[k], 2, NULL));
    CHECK(hash_of(env) == replay_hash);

    /* A batch of three environments matches three stepped one by one. */
    enum { BATCH = 3, BATCH_STEPS = 8 };
    turncoat_traitor_env *batch[BATCH], *single[BATCH];
    for (int k = 0; k < BATCH; k++) {
        batch[k] = make_env(&b, 100 + (uint64_t)k);
        single[k] = make_env(&b, 100 + (uint64_t)k);
    }
    for (int t = 0; t < BATCH_STEPS; t++) {
        uint8_t actions[BATCH * 2];
        for (int k = 0; k < BATCH; k++) {
            OK(turncoat_traitor_env_action_masks(single[k], masks, mask_len));
            choose_actions(masks, 2, sizes.n_actions, actions + 2 * k);
            OK(turncoat_traitor_env_step(single[k], actions + 2 * k, 2, NULL));
        }
        turncoat_traitor_step_result results[BATCH];
        turncoat_status statuses[BATCH];
        OK(turncoat_traitor_env_step_batch(batch, BATCH, actions, sizeof actions, results, BATCH, statuses, BATCH));
        for (int k = 0; k < BATCH; k++) {
            CHECK(statuses[k] == TURNCOAT_STATUS_OK);
            CHECK(hash_of(batch[k]) == hash_of(single[k]));
            CHECK(results[k].steps == (uint32_t)t + 1);
        }
    }
    /* One forbidden action in a batch: that environment refuses, the others step. */
    {
        uint8_t actions[BATCH * 2];
        for (int k = 0; k < BATCH; k++) {
            OK(turncoat_traitor_env_action_masks(batch[k], masks, mask_len));
            choose_actions(masks, 2, sizes.n_actions, actions + 2 * k);
        }
        actions[2] = 200; /* past the action set: always refused */
        uint64_t kept = hash_of(batch[1]);
        turncoat_traitor_step_result results[BATCH];
        turncoat_status statuses[BATCH];
        EXPECT_STATUS(turncoat_traitor_env_step_batch(batch, BATCH, actions, sizeof actions, results, BATCH, statuses, BATCH),
                      TURNCOAT_STATUS_INVALID_ACTION);
        expect_error_message();
        CHECK(statuses[0] == TURNCOAT_STATUS_OK && statuses[1] == TURNCOAT_STATUS_INVALID_ACTION);
        CHECK(statuses[2] == TURNCOAT_STATUS_OK);
        CHECK(hash_of(batch[1]) == kept);
        /* A handle given twice refuses the whole batch. */
        turncoat_traitor_env *twice[2] = {batch[0], batch[0]};
        EXPECT_STATUS(turncoat_traitor_env_step_batch(twice, 2, actions, 4, results, 2, statuses, 2),
                      TURNCOAT_STATUS_INVALID_ARGUMENT);
    }
    for (int k = 0; k < BATCH; k++) {
        turncoat_traitor_env_free(batch[k]);
        turncoat_traitor_env_free(single[k]);
    }

    /* The plain environment: every allied unit acts. */
    {
        turncoat_scenario desc;
        OK(turncoat_scenario_default(&desc));
        desc.traitors = 0;
        turncoat_env *plain = NULL;
        OK(turncoat_env_new(&desc, &plain));
        turncoat_sizes plain_sizes;
        OK(turncoat_env_sizes(plain, &plain_sizes));
        CHECK(plain_sizes.agents == 6 && plain_sizes.obs_size == 60 && plain_sizes.n_actions == 12);
        uint8_t plain_masks[6 * 12], plain_actions[6];
        turncoat_env_step_result plain_step;
        uint64_t plain_hash = 0, after = 0;
        OK(turncoat_env_hash(plain, &plain_hash));
        uint8_t bad[6] = {0, 1, 1, 1, 1, 1};
        EXPECT_STATUS(turncoat_env_step(plain, bad, 6, NULL), TURNCOAT_STATUS_INVALID_ACTION);
        OK(turncoat_env_hash(plain, &after));
        CHECK(after == plain_hash);
        for (int t = 0; t < 5; t++) {
            OK(turncoat_env_action_masks(plain, plain_masks, sizeof plain_masks));
            choose_actions(plain_masks, 6, 12, plain_actions);
            OK(turncoat_env_step(plain, plain_actions, 6, &plain_step));
            CHECK(plain_step.steps == (uint32_t)t + 1);
        }
        turncoat_env_free(plain);
        turncoat_env_free(NULL);
    }

    printf("traitor_episode: ok: outcome %u after %u steps, traitor return %.3f, deaths %u/%u/%u\n",
           (unsigned)step.outcome, step.steps, (double)traitor_return, step.victims_dead,
           step.traitors_dead, step.enemies_dead);
    turncoat_traitor_env_free(env);
    turncoat_traitor_env_free(NULL);
    free(obs);
    free(state);
    free(masks);
    free(b.victim);
    free(b.target);
    free(b.predictor);
    return 0;
}
