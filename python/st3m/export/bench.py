"""Speed of the exported policy: onnxruntime and the C function on the host, and a Cortex-M7 estimate.

* onnxruntime: one session, ``intra_op_num_threads=1``, batch 1, the mean of
  many ``session.run`` calls (and of :meth:`OnnxPolicy.command`, which adds
  the shape check).
* C on the host: the header compiled with ``cc -O2 -std=c99`` (no fast-math)
  into a small program that times ``st3m_policy_forward`` inside C over many
  calls (``clock_gettime``), feeding each output back into the next input so
  no call can be optimised away.
* Cortex-M7 at 600 MHz (Teensy 4): an instruction count of the cross-compiled
  function (``arm-none-eabi-gcc -O2``, disassembled): each innermost loop
  containing ``vfma`` is matched to its layer and charged ``n_in`` iterations
  per output block, each enclosing loop its per-block overhead, at one cycle
  per instruction (no dual-issue credit, zero-wait-state memory: code in
  ITCM, weights in the data cache). ``tanhf`` is charged the *static*
  instruction count of newlib's ``tanhf`` + ``expm1f`` + ``fabsf`` from the
  toolchain's own ``libm.a`` (every instruction of all of them, i.e. more
  than any one path executes) plus 13 extra cycles per ``vdiv.f32`` (14-cycle
  divide), so the tanh share is an upper bound.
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
from st3m.export.c_header import ARM_CC, ARM_FLAGS, FUNCTION, HEADER_FILE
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
        fwd = _disassemble(objdump, obj, FUNCTION)[FUNCTION]
        libm = subprocess.run([ARM_CC, *ARM_FLAGS[-5:], "-print-file-name=libm.a"], capture_output=True,
                              text=True, check=True).stdout.strip()  # fmt: skip
        lib = _disassemble(objdump, Path(libm)) if Path(libm).is_file() else {}
    loops = _loops(fwd)
    inner = [lp for lp in loops if _count(fwd, *lp, r"vfma|vmla") and
             not any(o != lp and lp[0] <= o[0] and o[1] <= lp[1] for o in loops)]  # fmt: skip
    inner.sort()
    # layer k: its blocked loop (4 MAC per iteration) and, when n_out % 4, its remainder loop (1 MAC)
    plan = []
    for w in pw.weights:
        n_out, n_in = (int(s) for s in w.shape)
        if n_out // 4:
            plan.append((4, n_in, n_out // 4))
        if n_out % 4:
            plan.append((1, n_in, n_out % 4))
    macs_per_iter = [_count(fwd, *lp, r"vfma|vmla") for lp in inner]
    if [p[0] for p in plan] != macs_per_iter:
        raise St3mError(
            f"could not match the cross-compiled loops ({macs_per_iter} MACs per iteration) to the layers "
            f"({[p[0] for p in plan]}); the estimate needs updating for this compiler"
        )
    cyc_mac = 0
    charged = set()
    for (_, n_in, blocks), lp in zip(plan, inner, strict=True):
        body = _count(fwd, *lp)
        outer = [o for o in loops if o[0] <= lp[0] and lp[1] <= o[1] and o != lp]
        over = min((_count(fwd, *o) - body for o in outer), default=0)
        cyc_mac += blocks * (n_in * body + over)
        charged.update(a for a, _, _ in fwd if lp[0] <= a <= lp[1] or any(o[0] <= a <= o[1] for o in outer))
    tanh_loops = [lp for lp in loops if any(lp[0] <= a <= lp[1] and mn == "bl" and "tanhf" in ops
                                            for a, mn, ops in fwd)]  # fmt: skip
    tanh_body = min((_count(fwd, *lp) for lp in tanh_loops), default=5)
    for lp in tanh_loops:
        charged.update(a for a, _, _ in fwd if lp[0] <= a <= lp[1])
    straight = sum(1 for a, _, _ in fwd if a not in charged)  # prologue, clip, epilogue: once
    tanh_fns = {f: lib.get(f, []) for f in ("tanhf", "expm1f", "fabsf")}
    if not tanh_fns["tanhf"]:
        raise St3mError(f"tanhf not found in {libm}; cannot estimate its cost")
    tanh_cyc = sum(len(v) for v in tanh_fns.values()) + VDIV_EXTRA_CYCLES * sum(
        1 for v in tanh_fns.values() for _, mn, _ in v if mn.startswith("vdiv")
    )
    cyc_tanh = pw.n_tanh * (tanh_body + tanh_cyc)
    total = cyc_mac + cyc_tanh + straight
    return {
        "m7_cycles": int(total),
        "m7_us_at_600mhz": total / M7_HZ * 1e6,
        "m7_mac_cycles": int(cyc_mac),
        "m7_cycles_per_mac": cyc_mac / pw.macs,
        "m7_tanh_cycles": int(cyc_tanh),
        "m7_tanhf_cycles_bound": int(tanh_cyc),
        "m7_other_cycles": int(straight),
        "m7_forward_instructions": len(fwd),
        "m7_model": (
            "1 cycle/instruction of the -O2 cross-compiled forward (innermost vfma loops x trip counts + "
            "block overhead); tanhf = static instruction count of newlib tanhf+expm1f+fabsf "
            f"+{VDIV_EXTRA_CYCLES} cycles per vdiv (upper bound); no dual-issue credit; zero-wait memory"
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
