"""Scenario section [coupling]: the co-simulation master algorithm (owned by orchestrator)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class CouplingSettings(BaseModel):
    """Lockstep coupling of the fluid and DDA units over fixed windows."""

    model_config = ConfigDict(extra="forbid")

    scheme: Literal["serial", "parallel", "implicit"] = Field("serial")
    mode: Literal["one-way", "two-way"] = Field("one-way")
    window_s: float = Field(0.01, gt=0, description="coupling window (communication step), s")
    duration_s: float = Field(30.0, gt=0, description="simulated time, s")
    acceleration: Literal["none", "aitken", "iqn-ils"] = Field("aitken")
    tolerance: float = Field(1e-6, gt=0, lt=1, description="relative interface residual")
    max_iterations: int = Field(50, ge=1, le=1000)
    initial_relaxation: float = Field(0.5, gt=0, le=1)
    transport: Literal["inproc", "fmu", "zmq"] = Field("inproc")
    fluid_endpoint: str = Field(
        "tcp://127.0.0.1:5555", description="zmq transport: where the fluid unit service listens"
    )
    dda_endpoint: str = Field(
        "tcp://127.0.0.1:5556", description="zmq transport: where the DDA unit service listens"
    )
    timeout_s: float = Field(
        60.0, gt=0, description="zmq transport: longest wait for a unit's reply to a step, s"
    )
