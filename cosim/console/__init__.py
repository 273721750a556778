"""The command line every tool shares: :mod:`~cosim.console.cli`.

One parser (a malformed command line is one ``error:`` line, exit status 2), one signal handler (SIGTERM,
SIGINT, SIGHUP stop a run between macro steps), one exit-status table, and the ``robofish COMMAND`` console
script. Stands above :mod:`cosim.stepping` (the stop request) so that every tool above may use it.
"""
