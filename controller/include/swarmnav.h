/*
 * swarmnav.h: C ABI of the `controller` crate (Rust feature `ffi`).
 *
 * Raw swarm state in, field angle theta_m (rad, in (-pi, pi]) out. Every
 * function returns a status (SWARMNAV_OK = 0) and writes theta_m: the
 * controller's answer when the status is SWARMNAV_OK, otherwise the safe value
 * SWARMNAV_SAFE_THETA_M. No function panics, allocates or keeps state.
 *
 * The caller guarantees that every non-null pointer points to as many
 * float-aligned values as documented below, valid during the call.
 *
 * Checks run in this order, and the first failure is the status: the theta_m
 * pointer, the state pointer, n (0, > SWARMNAV_MAX_SWIMMERS), the state's
 * array pointers, then the policy (pointer, encoding, sizes), then the values
 * (finiteness, radius, swarm size), then the network's output.
 *
 * Kept in sync with controller/src/ffi.rs and controller/src/status.rs by the
 * test controller/tests/c_abi.rs.
 */
#ifndef SWARMNAV_H
#define SWARMNAV_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Status codes (Rust: controller::Status). */
#define SWARMNAV_OK 0                     /* theta_m is the answer */
#define SWARMNAV_LENGTH_MISMATCH 1        /* arrays differ in length */
#define SWARMNAV_NO_SWIMMERS 2            /* n == 0 */
#define SWARMNAV_SWARM_SIZE_MISMATCH 3    /* n differs from the policy's swimmers */
#define SWARMNAV_NON_FINITE_INPUT 4       /* NaN or infinity in the state or target */
#define SWARMNAV_INVALID_TARGET 5         /* target radius <= 0 */
#define SWARMNAV_NON_FINITE_OBSERVATION 6 /* finite inputs whose encoding overflowed */
#define SWARMNAV_NON_FINITE_OUTPUT 7      /* network output not finite (corrupt weights) */
#define SWARMNAV_INVALID_POLICY 8         /* inconsistent policy sizes or unknown index */
#define SWARMNAV_NULL_POINTER 9           /* a required pointer is null or misaligned */
#define SWARMNAV_TOO_MANY_SWIMMERS 10     /* n > SWARMNAV_MAX_SWIMMERS */

/* theta_m written with every status other than SWARMNAV_OK. */
#define SWARMNAV_SAFE_THETA_M 0.0f
#define SWARMNAV_MAX_SWIMMERS 64
#define SWARMNAV_MAX_HIDDEN 128

/* Observation encodings (Rust: sim::obs::Encoding::ALL order). */
#define SWARMNAV_ENCODING_FULL 0         /* 3N+3 */
#define SWARMNAV_ENCODING_POSITIONS 1    /* 2N+3 */
#define SWARMNAV_ENCODING_MEAN 2         /* 6 */
#define SWARMNAV_ENCODING_MEAN_FREE 3    /* 6 */
#define SWARMNAV_ENCODING_FULL_BEARING 4 /* 3N+4 */
#define SWARMNAV_ENCODING_RELATIVE 5     /* 3N+1 */
#define SWARMNAV_ENCODING_EGO 6          /* 3N+1, actions relative to the bearing */
#define SWARMNAV_ENCODING_EGO_RAYS 7     /* 3N+9; no map through the C ABI: every ray reads its range */
#define SWARMNAV_ENCODING_EGO_SORTED 8   /* 3N+1, ego with the rows sorted (free nearest the target first) */
#define SWARMNAV_ENCODING_EGO_PATH 9   /* 3N+1+8, ego-rays in the frame of the map planner's path */
#define SWARMNAV_ENCODING_EGO_PATH_LIFT 10 /* 3N+1+8, ego-path with sight lines lifted off the walls */
#define SWARMNAV_ENCODING_EGO_PATH_SORTED 11 /* 3N+1+8, ego-path with the rows sorted (free nearest the origin swimmer first) */

/* A swarm: n entries behind each pointer. */
typedef struct swarmnav_state {
    const float *x;          /* positions x (um) */
    const float *y;          /* positions y (um) */
    const float *phi;        /* orientations (rad) */
    const uint8_t *absorbed; /* nonzero = absorbed by the target */
    size_t n;                /* number of swimmers, 1..=SWARMNAV_MAX_SWIMMERS */
    float target_x;          /* target centre (um) */
    float target_y;
    float target_r;          /* target radius (um), > 0 */
} swarmnav_state;

/* A policy's arrays, OBS = observation length of (encoding, swimmers),
 * H = hidden. Input-major: w1[j * H + i] is the weight from input j to hidden
 * unit i; w2[j * H + i] from first-layer unit j to second-layer unit i. */
typedef struct swarmnav_policy {
    uint32_t encoding;     /* SWARMNAV_ENCODING_* */
    uint32_t swimmers;     /* swarm size trained for */
    uint32_t hidden;       /* H, 1..=SWARMNAV_MAX_HIDDEN */
    const float *w1;       /* [OBS * H] */
    const float *b1;       /* [H] */
    const float *w2;       /* [H * H] */
    const float *b2;       /* [H] */
    const float *w3;       /* [H] */
    float b3;              /* output bias */
    const float *obs_mean; /* [OBS] */
    const float *obs_var;  /* [OBS] */
} swarmnav_policy;

/* The classical per-swimmer steering controller (any n). */
uint8_t swarmnav_baseline(const swarmnav_state *state, float *theta_m);

/* Full one-off check of a policy (sizes, finite values, variances >= 0). */
uint8_t swarmnav_policy_check(const swarmnav_policy *policy);

/* The learned policy on a state (sizes checked per call, values not: call
 * swarmnav_policy_check once first). */
uint8_t swarmnav_policy_act(const swarmnav_policy *policy, const swarmnav_state *state, float *theta_m);

/* Number of policies compiled into the library. */
size_t swarmnav_exported_count(void);

/* Compiled-in policy number index on a state. */
uint8_t swarmnav_exported_act(size_t index, const swarmnav_state *state, float *theta_m);

#ifdef __cplusplus
}
#endif

#endif /* SWARMNAV_H */
