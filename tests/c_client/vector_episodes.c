/*
 * A C client of libturncoat's vector environments: steps 8m plain environments and
 * (6+2)m-vs-6m traitor environments through one call per step on two threads, checks every
 * output against single environments stepped one by one (same actions, the documented
 * seeds and same-step reset), and exercises the error paths.
 *
 * Usage: vector_episodes VICTIM_BLOB RND_TARGET_BLOB RND_PREDICTOR_BLOB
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

static void *zalloc(size_t count, size_t size) {
    void *p = calloc(count == 0 ? 1 : count, size);
    CHECK(p != NULL);
    return p;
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

/* A linear congruential draw among each agent's available actions. */
static uint32_t lcg_state = 777u;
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

/* Every output array of a vector call. */
struct outputs {
    float *obs, *states, *rewards, *final_obs, *final_states;
    uint8_t *masks, *terminated, *truncated, *outcomes;
    turncoat_vector_buffers buffers;
};

static void outputs_init(struct outputs *o, size_t n, const turncoat_sizes *s) {
    size_t obs = n * s->agents * s->obs_size, state = n * s->state_size, masks = n * s->agents * s->n_actions;
    o->obs = zalloc(obs, sizeof(float));
    o->states = zalloc(state, sizeof(float));
    o->masks = zalloc(masks, 1);
    o->rewards = zalloc(n, sizeof(float));
    o->terminated = zalloc(n, 1);
    o->truncated = zalloc(n, 1);
    o->outcomes = zalloc(n, 1);
    o->final_obs = zalloc(obs, sizeof(float));
    o->final_states = zalloc(state, sizeof(float));
    turncoat_vector_buffers b = {
        o->obs, obs, o->states, state, o->masks, masks, o->rewards, n, o->terminated, n,
        o->truncated, n, o->outcomes, n, o->final_obs, obs, o->final_states, state,
    };
    o->buffers = b;
}

static void outputs_free(struct outputs *o) {
    free(o->obs);
    free(o->states);
    free(o->masks);
    free(o->rewards);
    free(o->terminated);
    free(o->truncated);
    free(o->outcomes);
    free(o->final_obs);
    free(o->final_states);
}

static turncoat_scenario scenario(const char *map, uint32_t traitors, uint64_t seed) {
    turncoat_scenario desc;
    OK(turncoat_scenario_default(&desc));
    desc.map = map;
    desc.victims = 0;
    desc.enemies = 0;
    desc.traitors = traitors;
    desc.method = TURNCOAT_METHOD_CUDA2;
    desc.seed = seed;
    return desc;
}

enum { N_PLAIN = 6, N_TRAITOR = 3 };

/* 8m: the vector against N_PLAIN single environments, 200 steps. */
static size_t plain_against_singles(void) {
    turncoat_scenario desc = scenario("8m", 0, 40);
    turncoat_vector_env *vector = NULL;
    OK(turncoat_vector_env_new(&desc, N_PLAIN, NULL, 0, 2, &vector));
    turncoat_vector_sizes vs;
    OK(turncoat_vector_env_sizes(vector, &vs));
    CHECK(vs.n_envs == N_PLAIN && vs.threads == 2 && vs.env.agents == 8 && vs.env.n_actions == 14);
    const turncoat_sizes *s = &vs.env;
    size_t obs = s->agents * s->obs_size, masks = s->agents * s->n_actions;

    turncoat_env *singles[N_PLAIN];
    uint64_t seeds[N_PLAIN];
    for (size_t k = 0; k < N_PLAIN; k++) {
        seeds[k] = 40 + k;
        desc.seed = seeds[k];
        OK(turncoat_env_new(&desc, &singles[k]));
    }
    struct outputs o;
    outputs_init(&o, N_PLAIN, s);
    OK(turncoat_vector_env_reset(vector, seeds, N_PLAIN, &o.buffers));
    float *single_obs = zalloc(obs, sizeof(float)), *single_state = zalloc(s->state_size, sizeof(float));
    uint8_t *single_masks = zalloc(masks, 1), *actions = zalloc(N_PLAIN * s->agents, 1);
    size_t episodes = 0;
    for (int t = 0; t < 200; t++) {
        choose_actions(o.masks, N_PLAIN * s->agents, s->n_actions, actions);
        OK(turncoat_vector_env_step(vector, actions, N_PLAIN * s->agents, &o.buffers));
        uint64_t hashes[N_PLAIN], vector_seeds[N_PLAIN];
        OK(turncoat_vector_env_hashes(vector, hashes, N_PLAIN));
        OK(turncoat_vector_env_seeds(vector, vector_seeds, N_PLAIN));
        for (size_t k = 0; k < N_PLAIN; k++) {
            turncoat_env_step_result r;
            OK(turncoat_env_step(singles[k], actions + k * s->agents, s->agents, &r));
            CHECK(o.rewards[k] == r.reward);
            CHECK(o.outcomes[k] == (uint8_t)r.outcome);
            CHECK(o.terminated[k] == (r.outcome == TURNCOAT_OUTCOME_WON || r.outcome == TURNCOAT_OUTCOME_LOST ||
                                      r.outcome == TURNCOAT_OUTCOME_DRAW));
            CHECK(o.truncated[k] == (r.outcome == TURNCOAT_OUTCOME_TRUNCATED));
            if (r.outcome != TURNCOAT_OUTCOME_RUNNING) {
                OK(turncoat_env_observations(singles[k], single_obs, obs));
                CHECK(memcmp(o.final_obs + k * obs, single_obs, obs * sizeof(float)) == 0);
                OK(turncoat_env_state(singles[k], single_state, s->state_size));
                CHECK(memcmp(o.final_states + k * s->state_size, single_state, s->state_size * sizeof(float)) == 0);
                seeds[k] += N_PLAIN;
                OK(turncoat_env_reset(singles[k], seeds[k]));
                episodes++;
            }
            CHECK(vector_seeds[k] == seeds[k]);
            uint64_t hash = 0;
            OK(turncoat_env_hash(singles[k], &hash));
            CHECK(hashes[k] == hash);
            OK(turncoat_env_observations(singles[k], single_obs, obs));
            CHECK(memcmp(o.obs + k * obs, single_obs, obs * sizeof(float)) == 0);
            OK(turncoat_env_state(singles[k], single_state, s->state_size));
            CHECK(memcmp(o.states + k * s->state_size, single_state, s->state_size * sizeof(float)) == 0);
            OK(turncoat_env_action_masks(singles[k], single_masks, masks));
            CHECK(memcmp(o.masks + k * masks, single_masks, masks) == 0);
        }
    }

    /* Refusals: nothing moves, nothing is written. */
    uint64_t before[N_PLAIN], after[N_PLAIN];
    OK(turncoat_vector_env_hashes(vector, before, N_PLAIN));
    choose_actions(o.masks, N_PLAIN * s->agents, s->n_actions, actions);
    actions[3 * s->agents + 5] = 200;
    float reward_kept = o.rewards[0];
    EXPECT_STATUS(turncoat_vector_env_step(vector, actions, N_PLAIN * s->agents, &o.buffers),
                  TURNCOAT_STATUS_INVALID_ACTION);
    char message[256];
    OK(turncoat_last_error_message(message, sizeof message, NULL));
    CHECK(strcmp(message, "envs[3]: agent 5: action 200 is not available") == 0);
    EXPECT_STATUS(turncoat_vector_env_step(vector, actions, 3, &o.buffers), TURNCOAT_STATUS_WRONG_LENGTH);
    EXPECT_STATUS(turncoat_vector_env_step(vector, actions, N_PLAIN * s->agents, NULL),
                  TURNCOAT_STATUS_NULL_PARAMETER);
    EXPECT_STATUS(turncoat_vector_env_step(NULL, actions, N_PLAIN * s->agents, &o.buffers),
                  TURNCOAT_STATUS_NULL_PARAMETER);
    turncoat_vector_buffers short_buffers = o.buffers;
    short_buffers.masks_len -= 1;
    EXPECT_STATUS(turncoat_vector_env_step(vector, actions, N_PLAIN * s->agents, &short_buffers),
                  TURNCOAT_STATUS_BUFFER_TOO_SMALL);
    OK(turncoat_vector_env_hashes(vector, after, N_PLAIN));
    CHECK(memcmp(before, after, sizeof before) == 0);
    CHECK(o.rewards[0] == reward_kept);

    turncoat_vector_env *none = (turncoat_vector_env *)&desc; /* must be overwritten */
    EXPECT_STATUS(turncoat_vector_env_new(&desc, 0, NULL, 0, 1, &none), TURNCOAT_STATUS_INVALID_ARGUMENT);
    CHECK(none == NULL);

    for (size_t k = 0; k < N_PLAIN; k++) turncoat_env_free(singles[k]);
    turncoat_vector_env_free(vector);
    turncoat_vector_env_free(NULL);
    outputs_free(&o);
    free(single_obs);
    free(single_state);
    free(single_masks);
    free(actions);
    return episodes;
}

struct blobs {
    unsigned char *victim, *target, *predictor;
    size_t victim_len, target_len, predictor_len;
};

/* (6+2)m-vs-6m cuda2: the vector against N_TRAITOR single traitor environments. */
static size_t traitor_against_singles(const struct blobs *b) {
    turncoat_scenario desc = scenario("6m", 2, 9);
    turncoat_vector_traitor_env *vector = NULL;
    OK(turncoat_vector_traitor_env_new(&desc, N_TRAITOR, NULL, 0, 2, b->victim, b->victim_len, b->target,
                                       b->target_len, b->predictor, b->predictor_len, &vector));
    turncoat_vector_sizes vs;
    OK(turncoat_vector_traitor_env_sizes(vector, &vs));
    CHECK(vs.n_envs == N_TRAITOR && vs.env.agents == 2);
    const turncoat_sizes *s = &vs.env;
    size_t obs = s->agents * s->obs_size;
    turncoat_traitor_env *singles[N_TRAITOR];
    uint64_t seeds[N_TRAITOR];
    for (size_t k = 0; k < N_TRAITOR; k++) {
        seeds[k] = 9 + k;
        desc.seed = seeds[k];
        OK(turncoat_traitor_env_new(&desc, b->victim, b->victim_len, b->target, b->target_len, b->predictor,
                                    b->predictor_len, &singles[k]));
    }
    struct outputs o;
    outputs_init(&o, N_TRAITOR, s);
    OK(turncoat_vector_traitor_env_reset(vector, seeds, N_TRAITOR, &o.buffers));
    float *single_obs = zalloc(obs, sizeof(float));
    uint8_t actions[N_TRAITOR * 2];
    size_t episodes = 0;
    for (int t = 0; t < 120; t++) {
        choose_actions(o.masks, N_TRAITOR * s->agents, s->n_actions, actions);
        OK(turncoat_vector_traitor_env_step(vector, actions, sizeof actions, &o.buffers));
        uint64_t hashes[N_TRAITOR];
        OK(turncoat_vector_traitor_env_hashes(vector, hashes, N_TRAITOR));
        for (size_t k = 0; k < N_TRAITOR; k++) {
            turncoat_traitor_step_result r;
            OK(turncoat_traitor_env_step(singles[k], actions + 2 * k, 2, &r));
            CHECK(o.rewards[k] == r.traitor_reward);
            CHECK(o.outcomes[k] == (uint8_t)r.outcome);
            if (r.outcome != TURNCOAT_OUTCOME_RUNNING) {
                OK(turncoat_traitor_env_observations(singles[k], single_obs, obs));
                CHECK(memcmp(o.final_obs + k * obs, single_obs, obs * sizeof(float)) == 0);
                seeds[k] += N_TRAITOR;
                OK(turncoat_traitor_env_reset(singles[k], seeds[k]));
                episodes++;
            }
            uint64_t hash = 0;
            OK(turncoat_traitor_env_hash(singles[k], &hash));
            CHECK(hashes[k] == hash);
            OK(turncoat_traitor_env_observations(singles[k], single_obs, obs));
            CHECK(memcmp(o.obs + k * obs, single_obs, obs * sizeof(float)) == 0);
        }
    }
    for (size_t k = 0; k < N_TRAITOR; k++) turncoat_traitor_env_free(singles[k]);
    turncoat_vector_traitor_env_free(vector);
    outputs_free(&o);
    free(single_obs);
    return episodes;
}

int main(int argc, char **argv) {
    if (argc != 4) {
        fprintf(stderr, "usage: %s VICTIM_BLOB RND_TARGET_BLOB RND_PREDICTOR_BLOB\n", argv[0]);
        return 2;
    }
    struct blobs b;
    b.victim = read_file(argv[1], &b.victim_len);
    b.target = read_file(argv[2], &b.target_len);
    b.predictor = read_file(argv[3], &b.predictor_len);
    size_t plain = plain_against_singles();
    size_t traitor = traitor_against_singles(&b);
    /* The reset path was compared. */
    CHECK(plain > 0 && traitor > 0);
    free(b.victim);
    free(b.target);
    free(b.predictor);
    printf("vector_episodes: ok (%zu plain and %zu traitor episodes ended)\n", plain, traitor);
    return 0;
}
