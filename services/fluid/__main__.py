"""`python -m services.fluid [--bind ENDPOINT]`: the fluid unit as a ZeroMQ REP service.

The model is chosen by the scenario sent with `setup` (or the `model` option of the setup
request); binds to 127.0.0.1 unless told otherwise.
"""

import sys

from services.fluid.unit import FluidUnit
from services.protocol.server import main

sys.exit(main(FluidUnit, "fluid"))
