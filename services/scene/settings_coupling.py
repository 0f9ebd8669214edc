"""Scenario section [coupling]: the co-simulation master algorithm (owned by orchestrator)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

# A ZeroMQ endpoint the client may connect to: tcp://HOST:PORT (HOST a name, an IPv4 address
# or a bracketed IPv6 address) or ipc://PATH.
ENDPOINT = (r"^(tcp://([A-Za-z0-9][A-Za-z0-9.-]*|\[[0-9A-Fa-f:.]+\]):"
            r"([1-9][0-9]{0,3}|[1-5][0-9]{4}|6[0-4][0-9]{3}|65[0-4][0-9]{2}|655[0-2][0-9]|6553[0-5])"
            r"|ipc://[^\s]+)$")


class CouplingSettings(BaseModel):
    """Lockstep coupling of the fluid and DDA units over fixed windows."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False)

    scheme: Literal["serial", "parallel", "implicit"] = Field("serial")
    mode: Literal["one-way", "two-way"] = Field("one-way")
    window_s: float = Field(0.01, ge=1e-12, le=1e4,
                            description="coupling window (communication step), s")
    duration_s: float = Field(30.0, ge=1e-6, le=1e8, description="simulated time, s")
    acceleration: Literal["none", "aitken", "iqn-ils"] = Field("aitken")
    tolerance: float = Field(1e-6, ge=1e-15, lt=1, description="relative interface residual")
    max_iterations: int = Field(50, ge=1, le=1000)
    initial_relaxation: float = Field(0.5, ge=1e-6, le=1)
    transport: Literal["inproc", "fmu", "zmq"] = Field("inproc")
    fluid_endpoint: str = Field(
        "tcp://127.0.0.1:5555", pattern=ENDPOINT,
        description="zmq transport: where the fluid unit service listens (tcp://HOST:PORT or "
        "ipc://PATH)",
    )
    dda_endpoint: str = Field(
        "tcp://127.0.0.1:5556", pattern=ENDPOINT,
        description="zmq transport: where the DDA unit service listens (tcp://HOST:PORT or "
        "ipc://PATH)",
    )
    timeout_s: float = Field(
        60.0, ge=1e-3, le=86400.0,
        description="zmq transport: longest wait for a unit's reply to a step, s",
    )
    keys_dir: str = Field(
        "", description="zmq transport: CURVE keys folder written by `cosim keys DIR` (the "
        "client key and the server's public key); empty: $COSIM_KEYS_DIR, else no keys "
        "(services on loopback only)",
    )
