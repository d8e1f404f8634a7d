"""The ``morph`` command line (Typer). Commands are thin: parse, call one core function, print."""
