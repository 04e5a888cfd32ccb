#!/bin/sh
# breaks.sh - prove that fuzz_core catches each invariant: build the core with
# one deliberately wrong rule at a time (-DST3M_FUZZ_BREAK_<NAME>, see
# fuzz/README.md), fuzz it until an invariant fires or SECONDS pass, and print
# which invariant fired and how long it took.
#
#   fuzz/breaks.sh [SECONDS [FROM [NAME...]]]    (run from firmware/; make fuzz-breaks)
#     SECONDS  time limit per break (default 60)
#     FROM     seeds: start from fuzz/seeds_fuzz_core (default); empty: from nothing
#     NAME     the breaks to run (default: all)
# Exit status 1 if any break was not caught by the invariant it breaks.
# Environment: CLANG (default clang), B (build dir, default build), SEED (libFuzzer -seed, default 1).
set -u
SECONDS_MAX=${1:-60}
FROM=${2:-seeds}
[ $# -ge 2 ] && shift 2 || shift $#
CLANG=${CLANG:-clang}
B=${B:-build}
SEED=${SEED:-1}
CORE_DIR=lib/st3m_core/src
ALL="IDLE:disarmed_idle BOUNDS:outputs_bounded ARMING:arming HOLD:failsafe_timing DESCEND:failsafe_timing COUNTERS:counters TELEMETRY:telemetry POLICY:policy_fallback TOUCHDOWN:touchdown"
case "$FROM" in seeds | empty) ;; *) echo "breaks.sh: FROM must be seeds or empty, not '$FROM'" >&2; exit 2 ;; esac

pick=""
if [ $# -gt 0 ]; then
    for want in "$@"; do
        found=""
        for pair in $ALL; do [ "${pair%%:*}" = "$want" ] && found=$pair; done
        [ -n "$found" ] || { echo "breaks.sh: unknown break '$want' (one of: IDLE BOUNDS ARMING HOLD DESCEND COUNTERS TELEMETRY POLICY TOUCHDOWN)" >&2; exit 2; }
        pick="$pick $found"
    done
else
    pick=$ALL
fi

mkdir -p "$B/fuzz/breaks"
status=0
printf '%-10s %-17s %-17s %9s %10s\n' break expected fired seconds executions
for pair in $pick; do
    name=${pair%%:*}
    want=${pair#*:}
    bin="$B/fuzz/breaks/fuzz_core_$name"
    work="$B/fuzz/breaks/$name"
    rm -rf "$work"
    mkdir -p "$work/corpus"
    "$CLANG" -g -O1 -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all "-DST3M_FUZZ_BREAK_$name" \
        -I"$CORE_DIR" -o "$bin" fuzz/fuzz_core.c "$CORE_DIR"/*.c -lm || exit 2
    [ "$FROM" = seeds ] && cp fuzz/seeds_fuzz_core/* "$work/corpus/"
    t0=$(date +%s.%N)
    "./$bin" -seed="$SEED" -max_total_time="$SECONDS_MAX" -print_final_stats=1 \
        -artifact_prefix="$work/" "$work/corpus" >"$work/log" 2>&1
    t1=$(date +%s.%N)
    fired=$(sed -n 's/^INVARIANT \([a-z_]*\) violated.*/\1/p' "$work/log" | head -n 1)
    execs=$(sed -n 's/^stat::number_of_executed_units: *//p' "$work/log" | head -n 1)
    secs=$(echo "$t0 $t1" | awk '{printf "%.2f", $2 - $1}')
    printf '%-10s %-17s %-17s %9s %10s\n' "$name" "$want" "${fired:-none}" "$secs" "${execs:-?}"
    if [ "$fired" != "$want" ]; then
        status=1
        grep -m 1 '^INVARIANT' "$work/log" >&2
    fi
done
exit $status
