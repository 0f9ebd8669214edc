"""The orchestrator: steps the fluid and DDA units in lockstep and records every exchanged
signal (DESIGN.md, "Coupling" and "Observers and outputs").

- coupling/   algorithms: explicit serial (Gauss-Seidel), explicit parallel (Jacobi), implicit
              (per-window fixed point with save/restore, Aitken or IQN-ILS); they step units
              and know nothing of logging
- transports/ how a unit is reached (inproc now; fmu and zmq plug in behind the same contract)
- guard.py    timing, shape and NaN/Inf checks around every unit call
- runner.py   the window loop: set-up, algorithm, observers, and a clean end however it ends
- observers/  MCAP logger (a writer process), progress bar; they never step a unit
- readback.py, summary.py, replay.py, plots.py: what inspect, replay and report use
- commands/   the `cosim run | inspect | replay | report` subcommands
- testing.py  toy units with known answers and a failure injector, for tests
"""
