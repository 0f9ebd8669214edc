"""`python -m services.dda [--bind ENDPOINT]`: the DDA unit as a ZeroMQ REQ/REP service
(the transport lives in services.protocol.server; the unit knows nothing of it)."""

import sys

from services.dda.unit import DdaUnit
from services.protocol.server import main

if __name__ == "__main__":
    sys.exit(main(DdaUnit, "dda"))
