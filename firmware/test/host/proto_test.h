/* proto_test.h: assertion macros for test_protocol.c. Checks are counted;
 * a failure prints where and what, and main returns proto_test_result(). */
#ifndef PROTO_TEST_H
#define PROTO_TEST_H

#include <stdio.h>

static unsigned long proto_checks;
static unsigned long proto_failures;

#define PT_CHECK(cond)                                                                  \
    do {                                                                                \
        proto_checks++;                                                                 \
        if (!(cond)) {                                                                  \
            proto_failures++;                                                           \
            if (proto_failures <= 50u) {                                                \
                fprintf(stderr, "%s:%d: check failed: %s\n", __FILE__, __LINE__, #cond); \
            }                                                                           \
        }                                                                               \
    } while (0)

/* Like PT_CHECK, with context (a vector name) and two unsigned values. */
#define PT_CHECK_EQ(ctx, a, b)                                                                  \
    do {                                                                                        \
        const unsigned long pt_a_ = (unsigned long)(a), pt_b_ = (unsigned long)(b);             \
        proto_checks++;                                                                         \
        if (pt_a_ != pt_b_) {                                                                   \
            proto_failures++;                                                                   \
            if (proto_failures <= 50u) {                                                        \
                fprintf(stderr, "%s:%d: [%s] %s = %lu (0x%lx), expected %s = %lu (0x%lx)\n",  \
                        __FILE__, __LINE__, (ctx), #a, pt_a_, pt_a_, #b, pt_b_, pt_b_);         \
            }                                                                                   \
        }                                                                                       \
    } while (0)

static int proto_test_result(const char *name)
{
    printf("%s: %lu checks, %lu failures\n", name, proto_checks, proto_failures);
    return proto_failures == 0u ? 0 : 1;
}

#endif /* PROTO_TEST_H */
