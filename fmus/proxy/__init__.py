"""The native proxy FMU: its C sources (src/) and the builder (fmus.proxy.build) that compiles
them, with the FMI 2.0 headers the installed fmpy ships, against Debian's libzmq and msgpack-c
into an FMU for one unit service."""
