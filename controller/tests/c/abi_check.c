/* Drives libswarmnav.a through swarmnav.h on the cases in cases.h (written by
 * tests/c_abi.rs) and prints one line per answer: "<label> <status> <bits>".
 * The Rust test compares every line with the Rust calls, bit for bit. */
#include <stdio.h>
#include <string.h>

#include "swarmnav.h"
#include "cases.h"

static float f(uint32_t bits) {
    float v;
    memcpy(&v, &bits, sizeof v);
    return v;
}

static void to_floats(const uint32_t *bits, float *out, size_t n) {
    for (size_t i = 0; i < n; i++) out[i] = f(bits[i]);
}

static uint32_t bits_of(float v) {
    uint32_t b;
    memcpy(&b, &v, sizeof b);
    return b;
}

static float w1[sizeof W1 / 4], b1[HIDDEN], w2[HIDDEN * HIDDEN], b2[HIDDEN], w3[HIDDEN];
static float mean[OBS], var[OBS];

static void answer(const char *label, uint8_t status, float theta) {
    printf("%s %u %08x\n", label, (unsigned)status, (unsigned)bits_of(theta));
}

int main(void) {
    to_floats(W1, w1, sizeof W1 / 4);
    to_floats(B1, b1, HIDDEN);
    to_floats(W2, w2, HIDDEN * HIDDEN);
    to_floats(B2, b2, HIDDEN);
    to_floats(W3, w3, HIDDEN);
    to_floats(OBS_MEAN, mean, OBS);
    to_floats(OBS_VAR, var, OBS);
    swarmnav_policy p = {ENCODING, SWIMMERS, HIDDEN, w1, b1, w2, b2, w3, f(B3), mean, var};
    printf("check %u\n", (unsigned)swarmnav_policy_check(&p));
    printf("exported %u\n", (unsigned)swarmnav_exported_count());

    for (size_t k = 0; k < NCASES; k++) {
        float x[SWIMMERS], y[SWIMMERS], phi[SWIMMERS];
        to_floats(CASE_X[k], x, SWIMMERS);
        to_floats(CASE_Y[k], y, SWIMMERS);
        to_floats(CASE_PHI[k], phi, SWIMMERS);
        swarmnav_state s = {x, y, phi, CASE_ABS[k], CASE_N[k], f(CASE_T[k][0]), f(CASE_T[k][1]), f(CASE_T[k][2])};
        float theta = 123.0f;
        char label[32];
        uint8_t st = swarmnav_policy_act(&p, &s, &theta);
        snprintf(label, sizeof label, "policy%zu", k);
        answer(label, st, theta);
        theta = 123.0f;
        st = swarmnav_baseline(&s, &theta);
        snprintf(label, sizeof label, "baseline%zu", k);
        answer(label, st, theta);
        theta = 123.0f;
        st = swarmnav_exported_act(0, &s, &theta);
        snprintf(label, sizeof label, "exported%zu", k);
        answer(label, st, theta);
    }

    /* Misuse: every one is a status, never a crash. */
    float x[1] = {0}, theta = 123.0f;
    uint8_t st;
    uint8_t ab[1] = {0};
    swarmnav_state one = {x, x, x, ab, 1, 10.0f, 0.0f, 1.0f};
    st = swarmnav_baseline(NULL, &theta);
    answer("null_state", st, theta);
    printf("null_out %u\n", (unsigned)swarmnav_baseline(&one, NULL));
    swarmnav_state no_x = one;
    no_x.x = NULL;
    theta = 123.0f;
    st = swarmnav_baseline(&no_x, &theta);
    answer("null_x", st, theta);
    swarmnav_state many = one;
    many.n = 65;
    theta = 123.0f;
    st = swarmnav_baseline(&many, &theta);
    answer("too_many", st, theta);
    swarmnav_policy bad = p;
    bad.encoding = 99;
    theta = 123.0f;
    st = swarmnav_policy_act(&bad, &one, &theta);
    answer("bad_encoding", st, theta);
    printf("check_bad %u\n", (unsigned)swarmnav_policy_check(&bad));
    swarmnav_policy nan = p;
    nan.b3 = f(0x7fc00000u);
    printf("check_nan %u\n", (unsigned)swarmnav_policy_check(&nan));
    swarmnav_policy no_w = p;
    no_w.w2 = NULL;
    theta = 123.0f;
    st = swarmnav_policy_act(&no_w, &one, &theta);
    answer("null_w2", st, theta);
    return 0;
}
