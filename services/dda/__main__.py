"""`python -m services.dda [--bind ENDPOINT] [--keys DIR]`: the DDA unit as a ZeroMQ service
(wire protocol v2, services.protocol.server), on tcp://127.0.0.1:5556 by default; a
non-loopback address needs CURVE keys (`cosim keys DIR`) or --insecure. The unit runs in a
worker process, so this process stays small and always answers."""

import sys

from services.protocol.server import main

if __name__ == "__main__":
    sys.exit(main("services.dda.unit:DdaUnit", "dda"))
