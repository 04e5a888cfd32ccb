"""st3m wire protocol v1: messages, framing, the streaming decoder, authenticated frames.

The contract is ``protocol/SPEC.md``; ``protocol/vectors.json`` holds the
frames that this codec and the C codec in the firmware core must agree on.

>>> from st3m.protocol import Command, Decoder, encode
>>> frame = encode(Command((0.5, 0.5, 0.5), (0.0, 0.0)), seq=7)
>>> len(frame)
31
>>> [d.seq for d in Decoder().feed(frame)]
[7]
"""

from __future__ import annotations

from st3m.protocol.codec import (
    AUTH_TRAILER_LEN,
    CRC_LEN,
    FLAG_AUTH,
    HEADER_LEN,
    MAX_BODY_LEN,
    MAX_ENCODED_LEN,
    MAX_FRAME_LEN,
    PAYLOAD_LEN,
    PROTOCOL_VERSION,
    Auth,
    AuthTrailer,
    DecodeCounters,
    Decoded,
    Decoder,
    ErrorKind,
    decode_frame,
    encode,
    encode_body,
    f32_bits,
    f32_from_bits,
    frame_body,
    frame_len,
)
from st3m.protocol.messages import (
    TELEMETRY_ARM_REFUSAL_MASK,
    TELEMETRY_ARM_REFUSAL_SHIFT,
    TELEMETRY_FLAG_CMD_REJECTED,
    TELEMETRY_FLAG_IMU_FAULT,
    AltSensors,
    Arm,
    ArmRefusal,
    Command,
    KeyClear,
    KeyInfo,
    KeySet,
    Message,
    MessageType,
    NavUplink,
    Status,
    Telemetry,
    VehicleState,
    arm_refusal_reason,
)

__all__ = [
    "PROTOCOL_VERSION",
    "HEADER_LEN",
    "CRC_LEN",
    "PAYLOAD_LEN",
    "MAX_BODY_LEN",
    "MAX_ENCODED_LEN",
    "MAX_FRAME_LEN",
    "FLAG_AUTH",
    "AUTH_TRAILER_LEN",
    "Auth",
    "AuthTrailer",
    "KeySet",
    "KeyClear",
    "KeyInfo",
    "AltSensors",
    "MessageType",
    "Message",
    "Command",
    "Arm",
    "NavUplink",
    "Telemetry",
    "Status",
    "VehicleState",
    "TELEMETRY_FLAG_CMD_REJECTED",
    "TELEMETRY_FLAG_IMU_FAULT",
    "TELEMETRY_ARM_REFUSAL_SHIFT",
    "TELEMETRY_ARM_REFUSAL_MASK",
    "ArmRefusal",
    "arm_refusal_reason",
    "encode",
    "encode_body",
    "frame_body",
    "frame_len",
    "decode_frame",
    "Decoded",
    "Decoder",
    "DecodeCounters",
    "ErrorKind",
    "f32_bits",
    "f32_from_bits",
]
