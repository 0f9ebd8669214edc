"""`cosim` subcommands of the orchestrator: run, inspect, replay, report."""
