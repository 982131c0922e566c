"""Sub-commands of ``drake-grasp``: one module each, with ``register(subparsers)``.

A module's ``register`` adds its parser and sets ``handler`` to a function taking the parsed
arguments and returning the exit status. Heavy imports stay inside the handlers so that
``drake-grasp --help`` answers at once.
"""
