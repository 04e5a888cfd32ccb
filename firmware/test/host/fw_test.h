/* fw_test.h: a tiny assertion kit for the firmware host tests (test_fw_*.c).
 * Each test program counts checks and failures and exits non-zero on any
 * failure; `make -C firmware tests` runs them natively and under ASan+UBSan. */
#ifndef FW_TEST_H
#define FW_TEST_H

#include <math.h>
#include <stdio.h>

static int fw_test_checks;
static int fw_test_failures;

#define FW_CHECK(cond)                                                              \
    do {                                                                            \
        fw_test_checks++;                                                           \
        if (!(cond)) {                                                              \
            fw_test_failures++;                                                     \
            fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
        }                                                                           \
    } while (0)

#define FW_CHECK_NEAR(a, b, tol)                                                          \
    do {                                                                                  \
        double fw_a_ = (double)(a), fw_b_ = (double)(b);                                  \
        fw_test_checks++;                                                                 \
        if (!(fabs(fw_a_ - fw_b_) <= (double)(tol))) {                                    \
            fw_test_failures++;                                                           \
            fprintf(stderr, "%s:%d: %s = %.9g, expected %s = %.9g (tol %g)\n", __FILE__, \
                    __LINE__, #a, fw_a_, #b, fw_b_, (double)(tol));                       \
        }                                                                                 \
    } while (0)

#define FW_CHECK_EQ_INT(a, b)                                                                    \
    do {                                                                                         \
        long fw_a_ = (long)(a), fw_b_ = (long)(b);                                               \
        fw_test_checks++;                                                                        \
        if (fw_a_ != fw_b_) {                                                                    \
            fw_test_failures++;                                                                  \
            fprintf(stderr, "%s:%d: %s = %ld, expected %ld\n", __FILE__, __LINE__, #a, fw_a_, fw_b_); \
        }                                                                                        \
    } while (0)

static int fw_test_finish(const char *name)
{
    printf("%s: %d checks, %d failed\n", name, fw_test_checks, fw_test_failures);
    return fw_test_failures == 0 ? 0 : 1;
}

#endif /* FW_TEST_H */
