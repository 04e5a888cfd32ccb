"""Export the trained policy: ``policy.onnx`` (ground station) and ``st3m_policy.h`` (firmware)."""

from st3m.export.weights import PolicyWeights, load_policy, reference_command

__all__ = ["PolicyWeights", "load_policy", "reference_command", "export_onnx", "export_c"]


def __getattr__(name: str):
    # The exporters import onnx / run compilers; load them only when asked for.
    if name == "export_onnx":
        from st3m.export.onnx import export_onnx

        return export_onnx
    if name == "export_c":
        from st3m.export.c_header import export_c

        return export_c
    raise AttributeError(name)
