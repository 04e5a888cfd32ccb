/*
 * corpus_stats.c - run fuzz_core.c (built with -DFUZZ_CORE_STATS) over every
 * file of a corpus directory and print how many loop ticks were spent in each
 * vehicle state: a quick view of how deep the corpus reaches.
 *   make -C firmware fuzz-core-stats [CORPUS=build/fuzz/corpus_fuzz_core]
 */
#include <dirent.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);
extern unsigned long fuzz_core_seen[4];

int main(int argc, char **argv)
{
    static uint8_t buf[1 << 20];
    struct dirent *e;
    unsigned long n = 0;
    DIR *d;
    if (argc != 2 || (d = opendir(argv[1])) == NULL) {
        fprintf(stderr, "usage: corpus_stats DIR (a readable corpus directory)\n");
        return 2;
    }
    while ((e = readdir(d)) != NULL) {
        char path[4096];
        FILE *f;
        size_t len;
        if (e->d_name[0] == '.') continue;
        snprintf(path, sizeof path, "%s/%s", argv[1], e->d_name);
        if ((f = fopen(path, "rb")) == NULL) continue;
        len = fread(buf, 1, sizeof buf, f);
        fclose(f);
        LLVMFuzzerTestOneInput(buf, len);
        n++;
    }
    closedir(d);
    printf("%lu inputs; loop ticks in DISARMED %lu, ARMED %lu, FAILSAFE_HOLD %lu, FAILSAFE_DESCEND %lu\n", n,
           fuzz_core_seen[0], fuzz_core_seen[1], fuzz_core_seen[2], fuzz_core_seen[3]);
    return 0;
}
