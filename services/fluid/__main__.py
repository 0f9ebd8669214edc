"""`python -m services.fluid [--bind ENDPOINT] [--keys DIR]`: the fluid unit as a ZeroMQ
service (wire protocol v2, services.protocol.server), on tcp://127.0.0.1:5555 by default; a
non-loopback address needs CURVE keys (`cosim keys DIR`) or --insecure.

The model is chosen by the scenario sent with `setup` (or the `model` option of the setup
request). Files the model writes (an OpenFOAM case) go to the service's own work folder
(--work-dir), never to a path named by the client's scenario."""

import sys

from services.protocol.server import main

if __name__ == "__main__":
    sys.exit(main("services.fluid.unit:FluidUnit", "fluid"))
