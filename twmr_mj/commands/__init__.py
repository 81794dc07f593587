"""The ``twmr-mj`` commands: one module per command, each parsing its own arguments and
calling the library (``twmr_mj.cli`` assembles the parser and turns user errors into one line).

Every command module has ``add_parser(sub)`` (its subcommand, options and help) and
``run(args) -> int`` (the exit code). Shared pieces: ``common`` (the user-error type, path
checks, the run options, running one scenario, JSON), ``outputs`` (recording and viewing),
``batching`` (the options of the batch commands).
"""

COMMANDS = ("validate", "scenario", "compare", "replay", "listing", "reproduce", "tune", "sweep",
            "study")
"""The command modules in the order ``twmr-mj --help`` lists them."""
