"""``st3m_policy.h``: the policy as one self-contained C99 header for the firmware.

The header holds the weights as ``static const float`` arrays (``%.9g``, which
round-trips every float32 exactly) and one function::

    void st3m_policy_forward(const float *obs, float *act);   obs[20] -> act[5]

``act`` is the actuator command (throttle 0..1 x3, tilt rad x2), the same as
the ONNX model's ``command`` output: clip to [-1, 1] and the vehicle's
ActionMap are inside. No heap, no mutable globals, nothing beyond
``<math.h>`` (``fabsf``, and ``fmaf`` where the target has a hardware FMA). The
hidden-layer tanh is the header's own (:mod:`st3m.export.tanh_approx`: a piecewise
quartic table, max abs error 8.5e-8, odd, monotone, exactly +-1 from |x| >= 9), not
libm's ``tanhf``, which cost more than all the multiply-accumulates on the Cortex-M7.

The firmware core includes it as ``ST3M_POLICY_HEADER`` when built with
``ST3M_WITH_POLICY`` (``firmware/lib/st3m_core/src/st3m_fw.c``); it defines
``ST3M_POLICY_OBS_DIM`` as the core requires. The function is
``static inline`` by default so the header can be included anywhere without
duplicate symbols; define ``ST3M_POLICY_API`` as empty before including it in
exactly one ``.c`` to get an ordinary external function instead (the flash
and stack measurements and the host test library do this).

Each layer is its own function: sixteen outputs at a time (the rest in one
narrower block), the weights stored per block input-major
(:func:`blocked_weights`), four inputs per loop iteration with constant
offsets. Each input is loaded once per sixteen multiply-accumulates into
sixteen independent accumulators, each adding its inputs in order, so the
sums are the same as before and no ``-ffast-math`` is needed.

:func:`check_header` compiles it with the host gcc and clang
(the firmware core's flags, ``firmware/flags.mk``: ``-std=c99 -Wall -Wextra
-Werror -pedantic`` and more) and with ``arm-none-eabi-gcc`` for the Teensy 4 (Cortex-M7), and
reports flash (``arm-none-eabi-size``) and stack (``-fstack-usage``).
"""

from __future__ import annotations

import re
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from st3m.errors import St3mError
from st3m.export.c_literal import c_float
from st3m.export.tanh_approx import render_tanh_c
from st3m.export.weights import PolicyWeights, load_policy
from st3m.firmware.cflags import core_cflags
from st3m.sim.params import VehicleParams

__all__ = [
    "HEADER_FILE",
    "HOST_FLAGS",
    "ARM_FLAGS",
    "c_float",
    "blocked_weights",
    "render_header",
    "verify_header",
    "c_commands",
    "export_c",
    "check_header",
    "compile_host_library",
]

HEADER_FILE = "st3m_policy.h"
FUNCTION = "st3m_policy_forward"
# The firmware core's flags (firmware/flags.mk): the header is compiled inside st3m_fw.c.
HOST_FLAGS = core_cflags()
ARM_FLAGS = HOST_FLAGS + ("-mcpu=cortex-m7", "-mfpu=fpv5-d16", "-mfloat-abi=hard", "-mthumb", "-O2")
ARM_CC = "arm-none-eabi-gcc"
ARM_SIZE = "arm-none-eabi-size"
BLOCK = 16  # outputs per pass over the inputs (independent accumulators)
UNROLL = 4  # inputs per inner-loop iteration


def _blocks(n_out: int) -> list[tuple[int, int]]:
    """(first output, width) of each output block: full blocks of BLOCK, then the rest."""
    return [(o, min(BLOCK, n_out - o)) for o in range(0, n_out, BLOCK)]


def blocked_weights(w: np.ndarray) -> np.ndarray:
    """W (n_out, n_in) in the header's order: for each output block, for each input, the block's row.

    Returns a flat float32 array; ``st3m_policy_w{k}_[base + i * width + j] = W[o + j, i]``
    for the block ``(o, width)`` starting at ``base``.
    """
    w = np.asarray(w, np.float32)
    return np.concatenate([w[o : o + wb, :].T.ravel() for o, wb in _blocks(w.shape[0])])


def _render_layer(k: int, n_in: int, n_out: int) -> str:
    """C for ``y = b + W x`` of layer k: BLOCK accumulators per pass, UNROLL inputs per iteration.

    Each accumulator still adds its inputs in order 0..n_in-1 (the same sums as W x), so
    no reassociation and no -ffast-math; the blocking only saves loads and loop overhead.
    """
    mac = "ST3M_POLICY_MAC_"
    n_main = n_in - n_in % UNROLL

    def block(o: str, wb: int, ind: str) -> str:
        acc = [f"a{j}" for j in range(wb)]
        out = [f"{ind}float {', '.join(f'{a} = b[{o} + {j}]' for j, a in enumerate(acc))};\n"]
        if n_main:
            out.append(f"{ind}for (i = 0; i < {n_main}; i += {UNROLL}, w += {UNROLL * wb}) {{\n")
            for u in range(UNROLL):
                out.append(f"{ind}    xi = x[i + {u}];\n")
                out += [f"{ind}    {a} = {mac}({a}, w[{u * wb + j}], xi);\n" for j, a in enumerate(acc)]
            out.append(f"{ind}}}\n")
        for r in range(n_main, n_in):
            out.append(f"{ind}xi = x[{r}];\n")
            out += [f"{ind}{a} = {mac}({a}, w[{(r - n_main) * wb + j}], xi);\n" for j, a in enumerate(acc)]
        if n_in > n_main:
            out.append(f"{ind}w += {(n_in - n_main) * wb};\n")
        out += [f"{ind}y[{o} + {j}] = {a};\n" for j, a in enumerate(acc)]
        return "".join(out)

    blocks = _blocks(n_out)
    n_full = sum(1 for _, wb in blocks if wb == BLOCK)
    body = [
        f"/* layer {k}: y[0..{n_out}) = b + W x[0..{n_in}) */\n",
        f"static inline void st3m_policy_layer{k}_(const float *x, float *y);\n",
        f"static inline void st3m_policy_layer{k}_(const float *x, float *y)\n{{\n",
        f"    const float *w = st3m_policy_w{k}_;\n",
        f"    const float *b = st3m_policy_b{k}_;\n",
        "    float xi;\n",
        "    int i;\n" if n_main else "",
    ]
    if n_full:
        body.append("    int o;\n")
        body.append(f"    for (o = 0; o < {n_full * BLOCK}; o += {BLOCK}) {{\n")
        body.append(block("o", BLOCK, "        "))
        body.append("    }\n")
    for o, wb in blocks[n_full:]:
        body.append("    {\n")
        body.append(block(str(o), wb, "        "))
        body.append("    }\n")
    body.append("    (void)w;\n}\n\n")
    return "".join(body)


def _c_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _c_array(name: str, values: np.ndarray, per_line: int = 6) -> str:
    flat = [c_float(v) for v in np.asarray(values, np.float32).ravel()]
    lines = [", ".join(flat[i : i + per_line]) for i in range(0, len(flat), per_line)]
    body = ",\n    ".join(lines)
    return f"static const float {name}[{len(flat)}] = {{\n    {body}\n}};\n"


def render_header(pw: PolicyWeights, guard: str = "ST3M_POLICY_H") -> str:
    """The header text for ``pw``."""
    m = pw.metadata
    dims = [pw.obs_dim] + [int(w.shape[0]) for w in pw.weights]
    width = max(dims[1:-1] + [pw.act_dim])
    out: list[str] = []
    w = out.append
    w(
        "/* st3m_policy.h: generated by `st3m export --c`; do not edit.\n"
        " *\n"
        f" * Policy network {' -> '.join(map(str, dims))} (tanh hidden layers), then\n"
        " * act = offset + scale * clip(a, -1, 1): the actuator command\n"
        f" * ({', '.join(m.get('st3m.command_names', '').split(','))};\n"
        f" *  units {', '.join(m.get('st3m.command_units', '').split(','))}),\n"
        " * the same as the `command` output of policy.onnx.\n"
        " *\n"
        f" * Observation layout: {m.get('st3m.obs_layout', '')}\n"
        f" * Vehicle: {m.get('st3m.vehicle_name', '')}, sha256 {m.get('st3m.vehicle_sha256', '')}\n"
        f" * Run: {m.get('st3m.run_id', '')}; st3m {m.get('st3m.st3m_version', '')}\n"
        f" * {pw.macs} multiply-accumulates, {pw.n_tanh} tanh (its own, below) per call; no heap,\n"
        " * no mutable state.\n"
        " *\n"
        " * Default: static inline (include it anywhere). Define ST3M_POLICY_API as empty\n"
        " * before including it in one .c file for an external st3m_policy_forward().\n"
        " */\n"
    )
    w(f"#ifndef {guard}\n#define {guard}\n\n#include <math.h>\n\n")
    w('#ifdef __cplusplus\nextern "C" {\n#endif\n\n')
    macros = {
        "ST3M_POLICY_OBS_DIM": str(pw.obs_dim),
        "ST3M_POLICY_ACT_DIM": str(pw.act_dim),
        "ST3M_POLICY_MACS": f"{pw.macs}L",
        "ST3M_POLICY_OBS_LAYOUT": _c_string(m.get("st3m.obs_layout", "")),
        "ST3M_POLICY_COMMAND_NAMES": _c_string(m.get("st3m.command_names", "")),
        "ST3M_POLICY_COMMAND_UNITS": _c_string(m.get("st3m.command_units", "")),
        "ST3M_POLICY_VEHICLE_NAME": _c_string(m.get("st3m.vehicle_name", "")),
        "ST3M_POLICY_VEHICLE_SHA256": _c_string(m.get("st3m.vehicle_sha256", "")),
        "ST3M_POLICY_RUN_ID": _c_string(m.get("st3m.run_id", "")),
        "ST3M_POLICY_ST3M_VERSION": _c_string(m.get("st3m.st3m_version", "")),
    }
    for k, v in macros.items():
        w(f"#define {k} {v}\n")
    w("\n#ifndef ST3M_POLICY_API\n#define ST3M_POLICY_API static inline\n#endif\n\n")
    w(
        "/* One multiply-accumulate: a fused multiply-add where the FPU has one\n"
        " * (Cortex-M7 VFMA.F32), else a*b + c as two rounded operations. */\n"
        "#if defined(FP_FAST_FMAF) || defined(__FP_FAST_FMAF)\n"
        "#define ST3M_POLICY_MAC_(acc, w, x) fmaf((w), (x), (acc))\n"
        "#else\n"
        "#define ST3M_POLICY_MAC_(acc, w, x) ((acc) + (w) * (x))\n"
        "#endif\n\n"
    )
    w(f"ST3M_POLICY_API void {FUNCTION}(const float *obs, float *act);\n\n")
    for k, (wk, bk) in enumerate(zip(pw.weights, pw.biases, strict=True)):
        w(
            f"/* layer {k}: {wk.shape[1]} -> {wk.shape[0]}, weights in output blocks of {BLOCK}, "
            "input-major */\n"
        )
        w(_c_array(f"st3m_policy_w{k}_", blocked_weights(wk)))
        w(_c_array(f"st3m_policy_b{k}_", bk))
    w("/* clip(a, -1, 1) -> command: offset + scale * a (ActionMap of the vehicle) */\n")
    w(_c_array("st3m_policy_scale_", pw.scale))
    w(_c_array("st3m_policy_offset_", pw.offset))
    w("\n")
    w(render_tanh_c("st3m_policy_", "ST3M_POLICY_MAC_"))
    for k, wk in enumerate(pw.weights):
        w(_render_layer(k, int(wk.shape[1]), int(wk.shape[0])))
    # the forward pass, unrolled over layers (sizes are compile-time constants)
    w(f"ST3M_POLICY_API void {FUNCTION}(const float *obs, float *act)\n{{\n")
    w(f"    float h0[{width}];\n    float h1[{width}];\n    int k;\n")
    src = "obs"
    n_layers = len(pw.weights)
    for k, wk in enumerate(pw.weights):
        n_out = int(wk.shape[0])
        dst = f"h{k % 2}"
        w(f"    st3m_policy_layer{k}_({src}, {dst});\n")
        if k < n_layers - 1:
            w(
                f"    for (k = 0; k < {n_out}; ++k) {{\n"
                f"        {dst}[k] = st3m_policy_tanh_({dst}[k]);\n    }}\n"
            )
        src = dst
    w(
        f"    for (k = 0; k < {pw.act_dim}; ++k) {{\n"
        f"        float a = {src}[k];\n"
        "        a = a < -1.0f ? -1.0f : (a > 1.0f ? 1.0f : a); /* NaN stays NaN */\n"
        "        act[k] = st3m_policy_offset_[k] + st3m_policy_scale_[k] * a;\n"
        "    }\n"
        "}\n\n"
    )
    w("#ifdef __cplusplus\n}\n#endif\n\n")
    w(f"#endif /* {guard} */\n")
    return "".join(out)


# --------------------------------------------------------------------------- compiling
_UNIT = '#define ST3M_POLICY_API\n#include "{name}"\n'


def _run(cmd: list[str], cwd: Path) -> None:
    res = subprocess.run(cmd, cwd=cwd, capture_output=True, text=True)
    if res.returncode != 0:
        raise St3mError(
            f"the generated header does not compile cleanly:\n  {' '.join(cmd)}\n{res.stderr.strip()}\n"
            "this is an exporter bug, please report it"
        )


def compile_host_library(header: str | Path, out: str | Path, cc: str = "cc") -> Path:
    """Build a shared library exporting ``st3m_policy_forward`` (``cc -O2 -std=c99``, no fast-math)."""
    return _compile_host(Path(header).resolve(), Path(out).resolve(), cc, [])


def _compile_host(header: Path, out: Path, cc: str, extra: list[str]) -> Path:
    if shutil.which(cc) is None:
        raise St3mError(f"C compiler {cc!r} not found on PATH; install gcc (make sysdeps)")
    unit = out.with_suffix(".c")
    unit.write_text(_UNIT.format(name=header.name))
    _run(
        [cc, *HOST_FLAGS, *extra, "-O2", "-fPIC", "-shared", f"-I{header.parent}", "-o", str(out), str(unit),
         "-lm"],
        out.parent,
    )  # fmt: skip
    return out


def _fma_flags() -> list[str] | None:
    """Flags that make a host build take the header's ``fmaf`` path (the Cortex-M7's), when this CPU
    can run it but the default build does not: ``-mfma`` on an x86 with FMA; else None."""
    import platform

    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None  # aarch64 has FMA in its base ISA: the default build already takes that path
    try:
        return ["-mfma"] if "fma" in Path("/proc/cpuinfo").read_text().split() else None
    except OSError:
        return None


def c_commands(lib: Any, obs: np.ndarray) -> np.ndarray:
    """Run ``st3m_policy_forward`` of a loaded host library (ctypes) on each row of ``obs``."""
    import ctypes

    ptr = ctypes.POINTER(ctypes.c_float)
    x = np.ascontiguousarray(obs, np.float32)
    out = np.full((len(x), 5), np.nan, np.float32)
    f = lib.st3m_policy_forward
    for i in range(len(x)):
        f(x[i].ctypes.data_as(ptr), out[i].ctypes.data_as(ptr))
    return out


def verify_header(header: str | Path, pw: PolicyWeights, obs: np.ndarray | None = None) -> dict[str, Any]:
    """Run the header, compiled for this host, on ``obs`` (default :func:`check_observations`: edge
    cases and random points) and compare it with the policy ``pw`` (float64). Built with the host's
    default flags and, on an x86 with FMA, once more with ``-mfma``: the ``fmaf`` path the Cortex-M7
    takes (aarch64 takes it by default). Returns ``{"c_max_abs_diff", "c_checked_with"}``; raises
    St3mError when any command differs by more than :data:`~st3m.export.onnx.PARITY_TOL` (or is not
    finite)."""
    import ctypes

    from st3m.export.onnx import PARITY_TOL, check_observations

    cc = next((c for c in ("gcc", "clang", "cc") if shutil.which(c)), None)
    if cc is None:
        raise St3mError("no C compiler (gcc or clang) on PATH to check the header with; install gcc "
                        "(make sysdeps) or pass check=False")  # fmt: skip
    x = check_observations(dim=pw.obs_dim) if obs is None else np.asarray(obs, np.float32)
    want = pw.command(x)
    fma = _fma_flags()
    builds = [("", [])] + ([(" " + " ".join(fma), fma)] if fma else [])
    worst, checked = 0.0, []
    with tempfile.TemporaryDirectory(prefix="st3m_cpar_") as td:
        for tag, extra in builds:
            so = Path(td) / f"policy{len(checked)}.so"
            _compile_host(Path(header).resolve(), so, cc, extra)
            got = c_commands(ctypes.CDLL(str(so)), x).astype(np.float64)
            diff = np.abs(got - want)
            bad = ~(diff <= PARITY_TOL)  # NaN counts as bad
            if bad.any():
                i, j = np.argwhere(bad)[0]
                raise St3mError(
                    f"{header} ({cc}{tag}) disagrees with the policy by {diff[i, j]:.3g} > {PARITY_TOL:g} "
                    f"(observation {i}, command {j}: C {got[i, j]!r}, policy {want[i, j]!r}); the header "
                    "was not written by this exporter or is damaged: export it again"
                )
            worst = max(worst, float(diff.max()))
            checked.append(cc + tag)
    return {"c_max_abs_diff": worst, "c_checked_with": checked}


def check_header(header: str | Path, compilers: tuple[str, ...] = ("gcc", "clang")) -> dict[str, Any]:
    """Compile the header (as inline and as an external function) with each available compiler.

    Returns ``{"compiled_with": [...], "missing": [...], "flash_bytes", "text", "data", "bss",
    "stack_bytes"}`` (the last four only when ``arm-none-eabi-gcc`` is present).
    """
    header = Path(header).resolve()
    res: dict[str, Any] = {"compiled_with": [], "missing": []}
    with tempfile.TemporaryDirectory(prefix="st3m_c_") as td:
        tmp = Path(td)
        ext = tmp / "ext.c"
        ext.write_text(_UNIT.format(name=header.name))
        inl = tmp / "inline.c"  # the firmware's way: static inline, called through a pointer
        inl.write_text(
            f'#include "{header.name}"\n'
            "void (*st3m_policy_fn_ptr(void))(const float *, float *);\n"
            "void (*st3m_policy_fn_ptr(void))(const float *, float *) { return st3m_policy_forward; }\n"
        )
        inc = f"-I{header.parent}"
        for cc in compilers:
            if shutil.which(cc) is None:
                res["missing"].append(cc)
                continue
            for unit in (ext, inl):
                _run([cc, *HOST_FLAGS, "-O2", inc, "-c", "-o", str(unit.with_suffix(".o")), str(unit)], tmp)
            res["compiled_with"].append(cc)
        if shutil.which(ARM_CC) is None:
            res["missing"].append(ARM_CC)
            return res
        _run([ARM_CC, *ARM_FLAGS, "-fstack-usage", inc, "-c", "-o", "ext_arm.o", str(ext)], tmp)
        _run([ARM_CC, *ARM_FLAGS, inc, "-c", "-o", "inline_arm.o", str(inl)], tmp)
        res["compiled_with"].append(ARM_CC)
        res.update(_arm_costs(tmp / "ext_arm.o", tmp / "ext_arm.su"))
    return res


def _arm_costs(obj: Path, su: Path) -> dict[str, Any]:
    out: dict[str, Any] = {}
    if shutil.which(ARM_SIZE) is not None:
        lines = subprocess.run([ARM_SIZE, str(obj)], capture_output=True, text=True, check=True).stdout
        text, data, bss = (int(v) for v in lines.splitlines()[1].split()[:3])
        out.update(text=text, data=data, bss=bss, flash_bytes=text + data)
    stack: dict[str, int] = {}
    for line in su.read_text().splitlines():
        m = re.match(r".*:(\w+)\s+(\d+)\s+(\w+)", line)
        if m:
            stack[m.group(1)] = int(m.group(2))
    # forward's frame plus its deepest callee (dense is a leaf unless inlined; the tanh is inline)
    out["stack_bytes"] = stack.get(FUNCTION, 0) + stack.get("st3m_policy_dense_", 0)
    out["stack_frames"] = stack
    return out


def export_c(
    model_or_path: Any,
    out_dir: str | Path,
    *,
    vehicle: VehicleParams | str | Path | None = None,
    run_id: str | None = None,
    filename: str = HEADER_FILE,
    check: bool = True,
    weights: PolicyWeights | None = None,
) -> dict[str, Any]:
    """Write ``out_dir/st3m_policy.h``; returns ``{"path", "macs", ...}`` and, with ``check``, the
    :func:`check_header` (compilers, Cortex-M7 flash and stack) and :func:`verify_header` (numeric
    parity with the policy) results.

    ``weights`` skips loading when the caller already has them (``st3m export --onnx --c``).
    """
    pw = weights if weights is not None else load_policy(model_or_path, vehicle=vehicle, run_id=run_id)[0]
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / filename
    path.write_text(render_header(pw))
    res: dict[str, Any] = {"path": str(path), "macs": pw.macs, "n_tanh": pw.n_tanh, "n_params": pw.n_params}
    if check:
        res.update(check_header(path))
        res.update(verify_header(path, pw))
    return res
