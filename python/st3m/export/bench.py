"""Speed of the exported policy: onnxruntime and the C function on the host, and a Cortex-M7 estimate.

* onnxruntime: one session, ``intra_op_num_threads=1``, batch 1, the mean of
  many ``session.run`` calls (and of :meth:`OnnxPolicy.command`, which adds
  the shape check).
* C on the host: the header compiled with ``cc -O2 -std=c99`` (no fast-math)
  into a small program that times ``st3m_policy_forward`` inside C over many
  calls (``clock_gettime``), feeding each output back into the next input so
  no call can be optimised away.
* Cortex-M7 at 600 MHz (Teensy 4): an instruction count of the cross-compiled
  function (``arm-none-eabi-gcc -O2``, disassembled; the header calls nothing,
  so the whole pass is in it): each innermost loop containing ``vfma`` is
  matched to its layer's output block and charged its trip count
  (``n_in / UNROLL``) per block, each enclosing loop its per-block overhead;
  each tanh loop (one per hidden layer) is charged every instruction it
  contains per element (the table path plus the saturation path, more than
  any one input executes); the output clip loop ``act_dim`` times; the rest
  once. One cycle per instruction (no dual-issue credit, zero-wait-state
  memory: code in ITCM, weights in DTCM or the data cache), plus 13 extra
  cycles per ``vdiv.f32`` (none in the current header).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from st3m.errors import St3mError
from st3m.export.c_header import ARM_CC, ARM_FLAGS, BLOCK, FUNCTION, HEADER_FILE, UNROLL
from st3m.export.weights import PolicyWeights

__all__ = ["bench_onnx", "bench_c_host", "cortex_m7_estimate", "M7_HZ"]

M7_HZ = 600e6
VDIV_EXTRA_CYCLES = 13

_BENCH_C = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "%(header)s"
int main(int argc, char **argv)
{
    long n = argc > 1 ? atol(argv[1]) : 200000L, i;
    float obs[ST3M_POLICY_OBS_DIM], act[ST3M_POLICY_ACT_DIM];
    struct timespec t0, t1;
    double ns, sink = 0.0;
    int k;
    for (k = 0; k < ST3M_POLICY_OBS_DIM; ++k) obs[k] = 0.05f * (float)(k - 10);
    for (i = 0; i < 1000; ++i) st3m_policy_forward(obs, act);
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (i = 0; i < n; ++i) {
        st3m_policy_forward(obs, act);
        obs[15 + (i %% 5)] = act[i %% 5] - 0.5f; /* the output feeds the next input */
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    for (k = 0; k < ST3M_POLICY_ACT_DIM; ++k) sink += act[k];
    ns = (double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec);
    printf("%%.3f %%g\n", ns / (double)n, sink);
    return 0;
}
"""


def bench_onnx(path: str | Path, n: int = 20000) -> dict[str, float]:
    """Mean per-call latency (us) of onnxruntime at batch 1, one thread."""
    from st3m.control.onnx_policy import OnnxPolicy

    pol = OnnxPolicy(path, threads=1)
    sess, name = pol._sess, pol._input
    x = np.zeros((1, pol.obs_dim), np.float32)
    for _ in range(500):
        sess.run(["command"], {name: x})
    t0 = time.perf_counter()
    for _ in range(n):
        sess.run(["command"], {name: x})
    t1 = time.perf_counter()
    for _ in range(n):
        pol.command(x)
    t2 = time.perf_counter()
    return {"onnxruntime_us": (t1 - t0) / n * 1e6, "onnx_policy_command_us": (t2 - t1) / n * 1e6}


def bench_c_host(header: str | Path, n: int = 200000, cc: str = "cc") -> float:
    """Mean per-call latency (us) of st3m_policy_forward on the host, timed inside C."""
    if shutil.which(cc) is None:
        raise St3mError(f"C compiler {cc!r} not found on PATH; install gcc (make sysdeps)")
    header = Path(header).resolve()
    with tempfile.TemporaryDirectory(prefix="st3m_bench_") as td:
        src, exe = Path(td) / "bench.c", Path(td) / "bench"
        src.write_text(_BENCH_C % {"header": header.name})
        cmd = [cc, "-O2", "-std=c99", "-D_POSIX_C_SOURCE=199309L", f"-I{header.parent}", "-o", str(exe),
               str(src), "-lm"]  # fmt: skip
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise St3mError(f"building the C benchmark failed:\n{res.stderr}")
        out = subprocess.run([str(exe), str(n)], capture_output=True, text=True, check=True).stdout
    return float(out.split()[0]) / 1e3


# --------------------------------------------------------------------------- Cortex-M7 estimate
_INSN = re.compile(r"^\s*([0-9a-f]+):\s+([a-z][\w.]*)\s*(.*)$")
_BRANCH = re.compile(r"^b(?:eq|ne|cs|cc|hs|lo|mi|pl|vs|vc|hi|ls|ge|lt|gt|le)?(?:\.[nw])?$")


def _disassemble(objdump: str, obj: Path, func: str | None = None) -> dict[str, list[tuple[int, str, str]]]:
    """{function: [(address, mnemonic, operands)]} of real instructions (literal pools dropped)."""
    text = subprocess.run([objdump, "-d", "--no-show-raw-insn", str(obj)], capture_output=True, text=True,
                          check=True).stdout  # fmt: skip
    funcs: dict[str, list[tuple[int, str, str]]] = {}
    cur: list[tuple[int, str, str]] | None = None
    for line in text.splitlines():
        head = re.match(r"^[0-9a-f]+ <(\w+)>:$", line)
        if head:
            cur = funcs.setdefault(head.group(1), []) if func in (None, head.group(1)) else None
            continue
        m = _INSN.match(line)
        if m and cur is not None and not m.group(2).startswith("."):
            cur.append((int(m.group(1), 16), m.group(2), m.group(3)))
    return funcs


def _loops(insns: list[tuple[int, str, str]]) -> list[tuple[int, int]]:
    """(start, end) address ranges closed by a backward branch."""
    out = []
    for addr, mn, ops in insns:
        if _BRANCH.match(mn):
            t = re.match(r"([0-9a-f]+)\s", ops + " ")
            if t and int(t.group(1), 16) < addr:
                out.append((int(t.group(1), 16), addr))
    return out


def _count(insns, lo: int, hi: int, pat: str | None = None) -> int:
    return sum(1 for a, mn, _ in insns if lo <= a <= hi and (pat is None or re.match(pat, mn)))


def cortex_m7_estimate(pw: PolicyWeights, header: str | Path) -> dict[str, Any]:
    """Cycle estimate of one forward pass on a Cortex-M7 (see the module docstring for the model)."""
    objdump = "arm-none-eabi-objdump"
    if shutil.which(ARM_CC) is None or shutil.which(objdump) is None:
        raise St3mError(f"the Cortex-M7 estimate needs {ARM_CC} and {objdump} (make sysdeps)")
    header = Path(header).resolve()
    with tempfile.TemporaryDirectory(prefix="st3m_m7_") as td:
        unit, obj = Path(td) / "ext.c", Path(td) / "ext.o"
        unit.write_text(f'#define ST3M_POLICY_API\n#include "{header.name}"\n')
        cmd = [ARM_CC, *ARM_FLAGS, f"-I{header.parent}", "-c", "-o", str(obj), str(unit)]
        res = subprocess.run(cmd, capture_output=True, text=True)
        if res.returncode != 0:
            raise St3mError(f"cross-compiling the policy failed:\n{res.stderr}")
        funcs = _disassemble(objdump, obj)
    if FUNCTION not in funcs:
        raise St3mError(f"{FUNCTION} not found in the cross-compiled object; the estimate needs updating")
    if len(funcs) != 1 or any(mn == "bl" for _, mn, _ in funcs[FUNCTION]):
        raise St3mError(
            f"the cross-compiled forward calls other functions ({sorted(funcs)}); the estimate counts "
            "only inlined code and needs updating for this compiler"
        )
    fwd = funcs[FUNCTION]
    loops = _loops(fwd)

    def inside(a: tuple[int, int], b: tuple[int, int]) -> bool:
        return a != b and b[0] <= a[0] and a[1] <= b[1]

    def cost(lp: tuple[int, int]) -> int:  # one pass over [lo, hi]: 1/instruction, vdiv +13
        return _count(fwd, *lp) + VDIV_EXTRA_CYCLES * _count(fwd, *lp, r"vdiv")

    innermost = sorted(lp for lp in loops if not any(inside(o, lp) for o in loops))
    mac = [lp for lp in innermost if _count(fwd, *lp, r"vfma|vmla") and not _count(fwd, *lp, r"vabs")]
    # layer by layer: (MACs per iteration, iterations, times run) of each block group
    plan = []
    for w in pw.weights:
        n_out, n_in = (int(s) for s in w.shape)
        if n_in // UNROLL == 0:
            continue
        groups: dict[int, int] = {}
        for o in range(0, n_out, BLOCK):
            wb = min(BLOCK, n_out - o)
            groups[wb] = groups.get(wb, 0) + 1
        plan += [(wb * UNROLL, n_in // UNROLL, times) for wb, times in groups.items()]
    got = [_count(fwd, *lp, r"vfma|vmla") for lp in mac]
    if [p[0] for p in plan] != got:
        raise St3mError(
            f"could not match the cross-compiled loops ({got} MACs per iteration) to the layers "
            f"({[p[0] for p in plan]}); the estimate needs updating for this compiler"
        )
    charged: set[int] = set()

    def charge(lo: int, hi: int) -> None:
        charged.update(a for a, _, _ in fwd if lo <= a <= hi)

    cyc_mac = 0
    for (_, iters, times), lp in zip(plan, mac, strict=True):
        outer = [o for o in loops if inside(lp, o)]
        over = min((cost(o) - cost(lp) for o in outer), default=0)  # per-block work around the loop
        cyc_mac += times * (iters * cost(lp) + over)
        charge(*lp)
        for o in outer:
            charge(*o)
    # the tanh loops: one per hidden layer, every instruction inside charged on every pass
    # (table path and the saturation path: more than any one input executes)
    # overlapping loops (a compiler's loop split into paths) merged into regions
    regions: list[list[int]] = []
    for lo, hi in sorted(lp for lp in loops if not any(inside(m, lp) or m == lp for m in mac)):
        if regions and lo <= regions[-1][1]:
            regions[-1][1] = max(regions[-1][1], hi)
        else:
            regions.append([lo, hi])
    spans = [(lo, hi) for lo, hi in regions]
    tanh_loops = [lp for lp in spans if _count(fwd, *lp, r"vabs")]
    hidden = [int(w.shape[0]) for w in pw.weights[:-1]]
    if len(tanh_loops) != len(hidden):
        raise St3mError(
            f"found {len(tanh_loops)} tanh loops for {len(hidden)} hidden layers in the cross-compiled "
            "forward; the estimate needs updating for this compiler"
        )
    tanh_per_call = max(cost(lp) for lp in tanh_loops)
    cyc_tanh = sum(n * cost(lp) for n, lp in zip(hidden, tanh_loops, strict=True))
    for lp in tanh_loops:
        charge(*lp)
    # any other loop is the output clip/scale: charged act_dim passes
    rest = [lp for lp in spans if lp not in tanh_loops]
    cyc_out = 0
    for lp in rest:
        cyc_out += pw.act_dim * cost(lp)
        charge(*lp)
    straight = sum(1 + (VDIV_EXTRA_CYCLES if mn.startswith("vdiv") else 0) for a, mn, _ in fwd
                   if a not in charged)  # fmt: skip
    other = cyc_out + straight
    total = cyc_mac + cyc_tanh + other
    return {
        "m7_cycles": int(total),
        "m7_us_at_600mhz": total / M7_HZ * 1e6,
        "m7_mac_cycles": int(cyc_mac),
        "m7_cycles_per_mac": cyc_mac / pw.macs,
        "m7_tanh_cycles": int(cyc_tanh),
        "m7_tanh_cycles_per_call": int(tanh_per_call),
        "m7_other_cycles": int(other),
        "m7_forward_instructions": len(fwd),
        "m7_model": (
            "1 cycle/instruction of the -O2 cross-compiled forward (everything inlined, no calls): "
            "innermost vfma loops x trip counts + per-block overhead; tanh loops charged every "
            "instruction they contain per element (upper bound of the table path); output loop x "
            f"act_dim; straight code once; +{VDIV_EXTRA_CYCLES} per vdiv; no dual-issue credit; "
            "zero-wait memory (code in ITCM, weights in DTCM/cache)"
        ),
    }


def bench_policy(
    onnx_path: str | Path, pw: PolicyWeights, header: str | Path | None = None
) -> dict[str, Any]:
    res: dict[str, Any] = {"macs": pw.macs, "n_tanh": pw.n_tanh, "n_params": pw.n_params}
    res.update(bench_onnx(onnx_path))
    if header is not None:
        res["c_host_us"] = bench_c_host(header)
        res.update(cortex_m7_estimate(pw, header))
    return res


__all__ += ["bench_policy", "HEADER_FILE"]
