"""The exported policy's MLP, run in compiled numpy-free code: the ground station's per-tick fast path.

``st3m export --onnx`` writes one graph shape (:func:`st3m.export.onnx.build_onnx_model`):
``Gemm(W0, b0, transB) -> Tanh -> ... -> Gemm(Wk, bk) -> Clip(-1, 1) = action -> Mul(scale) ->
Add(offset) = command``. For one vehicle, onnxruntime's session call costs about 15 us, most of it
the call itself; the arithmetic (a 32-64-64-5 MLP) is about 6k multiply-adds. This module reads
that graph's weights straight from the ``.onnx`` file (protobuf, so the ground-station install
needs no ``onnx`` package), refuses any other graph shape, and evaluates it in a numba kernel:
the layers in float64, the last layer's output rounded to float32, then the clip, scale and offset
in float32 as the graph does them. The ONNX file stays the artifact;
:class:`st3m.control.onnx_policy.OnnxPolicy` checks on load that this kernel and onnxruntime agree
within :data:`PARITY_TOL` before it uses the kernel.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numba as nb
import numpy as np

from st3m.sim import fastmath as FM

__all__ = ["PARITY_TOL", "MlpWeights", "read_mlp", "mlp_forward"]

PARITY_TOL = 1e-5  # max abs difference on any command, any observation (export and run time alike)

_FLOAT = 1  # TensorProto.DataType.FLOAT


@dataclass(frozen=True)
class MlpWeights:
    """The exported MLP: ``weights[k]`` (out, in) and ``biases[k]`` (out,) float64 per layer (tanh
    between layers, none after the last); ``scale``, ``offset`` (act,) float32, the graph's action map."""

    weights: tuple[np.ndarray, ...]
    biases: tuple[np.ndarray, ...]
    scale: np.ndarray
    offset: np.ndarray

    @property
    def obs_dim(self) -> int:
        return int(self.weights[0].shape[1])

    @property
    def act_dim(self) -> int:
        return int(self.weights[-1].shape[0])

    @cached_property
    def packed(self) -> np.ndarray:
        """The layers in one float64 array (the kernel's layout: W_k transposed, (in, out) row-major,
        then b_k, per layer)."""
        pairs = zip(self.weights, self.biases, strict=True)
        return np.concatenate([a.ravel() for w, b in pairs for a in (np.ascontiguousarray(w.T), b)])

    @cached_property
    def sizes(self) -> np.ndarray:
        """(layers + 1,) int64: the input width, then each layer's output width."""
        return np.array([self.obs_dim] + [w.shape[0] for w in self.weights], dtype=np.int64)


# --------------------------------------------------------------------------- protobuf, the bare minimum
def _varint(b: bytes, i: int) -> tuple[int, int]:
    v = shift = 0
    while True:
        c = b[i]
        i += 1
        v |= (c & 0x7F) << shift
        if c < 0x80:
            return v, i
        shift += 7


def _fields(b: bytes) -> list[tuple[int, int, object]]:
    """One protobuf message -> [(field number, wire type, value)] (bytes for length-delimited)."""
    out: list[tuple[int, int, object]] = []
    i, n = 0, len(b)
    while i < n:
        key, i = _varint(b, i)
        num, wt = key >> 3, key & 7
        if wt == 0:
            v, i = _varint(b, i)
        elif wt == 1:
            v, i = b[i : i + 8], i + 8
        elif wt == 2:
            ln, i = _varint(b, i)
            v, i = b[i : i + ln], i + ln
        elif wt == 5:
            v, i = b[i : i + 4], i + 4
        else:
            raise ValueError(f"unsupported protobuf wire type {wt}")
        out.append((num, wt, v))
    return out


def _tensor(b: bytes) -> tuple[str, np.ndarray]:
    """TensorProto (dims 1, data_type 2, float_data 4, name 8, raw_data 9) -> (name, float32 array)."""
    dims: list[int] = []
    dtype, name, raw, floats = None, "", None, b""
    for num, wt, v in _fields(b):
        if num == 1 and wt == 0:
            dims.append(int(v))
        elif num == 1 and wt == 2:  # packed dims
            j = 0
            while j < len(v):
                d, j = _varint(v, j)
                dims.append(d)
        elif num == 2:
            dtype = v
        elif num == 4 and wt == 2:
            floats += v
        elif num == 4 and wt == 5:
            floats += v
        elif num == 8:
            name = v.decode()
        elif num == 9:
            raw = v
    if dtype != _FLOAT:
        raise ValueError(f"initializer {name!r} is not float32")
    data = raw if raw is not None else floats
    a = np.frombuffer(data, dtype="<f4").astype(np.float32)
    return name, a.reshape(dims) if dims else a.reshape(())


def _node(b: bytes) -> tuple[str, list[str], list[str], dict[str, object]]:
    """NodeProto (input 1, output 2, op_type 4, attribute 5) -> (op, inputs, outputs, int/float attrs)."""
    ins, outs, op, attrs = [], [], "", {}
    for num, _, v in _fields(b):
        if num == 1:
            ins.append(v.decode())
        elif num == 2:
            outs.append(v.decode())
        elif num == 4:
            op = v.decode()
        elif num == 5:
            an, val = "", None
            for anum, _, av in _fields(v):
                if anum == 1:
                    an = av.decode()
                elif anum == 2:
                    val = struct.unpack("<f", av)[0]
                elif anum == 3:
                    val = av
            attrs[an] = val
    return op, ins, outs, attrs


def read_mlp(path: str | Path) -> MlpWeights | None:
    """The MLP of an ``.onnx`` file written by ``st3m export --onnx``; None when the file holds any
    other graph (the caller then runs it with onnxruntime)."""
    try:
        model = _fields(Path(path).read_bytes())
        graph = next(v for num, wt, v in model if num == 7 and wt == 2)
        gf = _fields(graph)
        inits = dict(_tensor(v) for num, _, v in gf if num == 5)
        nodes = [_node(v) for num, _, v in gf if num == 1]
    except (ValueError, StopIteration, IndexError, UnicodeDecodeError, struct.error):
        return None
    ws: list[np.ndarray] = []
    bs: list[np.ndarray] = []
    x = None
    k = 0
    for op, ins, outs, attrs in nodes:
        if op == "Gemm":
            ok = len(ins) == 3 and (x is None or ins[0] == x) and attrs.get("transB") == 1
            ok = ok and attrs.get("transA", 0) == 0 and attrs.get("alpha", 1.0) == 1.0
            ok = ok and attrs.get("beta", 1.0) == 1.0 and ins[1] in inits and ins[2] in inits
            if not ok or len(ws) != k:
                return None
            w, b = inits[ins[1]], inits[ins[2]]
            if w.ndim != 2 or b.shape != (w.shape[0],) or (ws and w.shape[1] != ws[-1].shape[0]):
                return None
            ws.append(w.astype(np.float64))
            bs.append(b.astype(np.float64))
            x = outs[0]
        elif op == "Tanh":
            if len(ws) != k + 1 or ins != [x]:
                return None
            k += 1
            x = outs[0]
        else:
            break
    tail = nodes[len(ws) + k :]
    if not ws or k != len(ws) - 1 or [n[0] for n in tail] != ["Clip", "Mul", "Add"]:
        return None
    (_, cin, cout, _), (_, min_, mout, _), (_, ain, aout, _) = tail
    if len(cin) != 3 or cin[0] != x or cout != ["action"] or aout != ["command"]:
        return None
    lo, hi = inits.get(cin[1]), inits.get(cin[2])
    if lo is None or hi is None or float(lo) != -1.0 or float(hi) != 1.0:
        return None
    if min_[0] != "action" or ain[0] != mout[0]:
        return None
    scale, offset = inits.get(min_[1]), inits.get(ain[1])
    act = ws[-1].shape[0]
    if scale is None or offset is None or scale.shape != (act,) or offset.shape != (act,):
        return None
    return MlpWeights(tuple(np.ascontiguousarray(w) for w in ws), tuple(bs), scale.astype(np.float32),
                      offset.astype(np.float32))  # fmt: skip


# --------------------------------------------------------------------------- the kernel
def mlp_forward(mlp: MlpWeights, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, obs_dim) observations -> (command (N, act) float32, action (N, act) float32)."""
    x = np.ascontiguousarray(obs, dtype=np.float32)
    out = np.empty((2, x.shape[0], mlp.act_dim), dtype=np.float32)
    _forward(x, mlp.packed, mlp.sizes, mlp.scale, mlp.offset, out)
    return out[0], out[1]


@nb.njit(cache=True, error_model="numpy")  # NaN in, NaN out (as onnxruntime), never an exception
def _forward(x, packed, sizes, scale, offset, out):
    """``packed``: per layer k, W_k^T (sizes[k], sizes[k+1]) row-major then b_k, one after the other."""
    n_layers = sizes.shape[0] - 1
    width = 0
    for k in range(sizes.shape[0]):
        width = max(width, sizes[k])
    h = np.empty(width)
    y = np.empty(width)
    for i in range(x.shape[0]):
        m = x.shape[1]
        for c in range(m):
            h[c] = x[i, c]
        o = 0
        for k in range(n_layers):
            rows = sizes[k + 1]
            for r in range(rows):
                y[r] = 0.0
            for c in range(m):  # the rows' sums are independent: this inner loop vectorises
                hc = h[c]
                base = o + c * rows
                for r in range(rows):
                    y[r] += packed[base + r] * hc
            for r in range(rows):
                y[r] += packed[o + rows * m + r]
            o += rows * m + rows
            if k < n_layers - 1:
                for r in range(rows):
                    h[r] = FM.tanh(y[r])  # Cephes, a few ulp of math.tanh at a third of its cost
            else:
                for r in range(rows):
                    h[r] = y[r]
            m = rows
        for j in range(m):
            a = np.float32(h[j])
            if a < np.float32(-1.0):  # NaN compares false both ways and stays NaN
                a = np.float32(-1.0)
            elif a > np.float32(1.0):
                a = np.float32(1.0)
            out[1, i, j] = a
            out[0, i, j] = np.float32(a * scale[j]) + offset[j]
