"""`python -m services.dda`: reserved for the ZeroMQ service of the DDA unit (not built yet)."""

import sys

print("services.dda: the ZeroMQ service is not built yet; use `cosim dda SCENARIO`.",
      file=sys.stderr)
sys.exit(2)
