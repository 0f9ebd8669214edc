"""`python -m services.dda [--bind ENDPOINT]`: the DDA unit as a ZeroMQ REP service
(binds to 127.0.0.1 unless told otherwise)."""

import sys

from services.dda.unit import DdaUnit
from services.protocol.server import main

sys.exit(main(DdaUnit, "dda"))
