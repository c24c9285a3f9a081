"""Sub-commands of ``cosim``: one module each, with ``register(subparsers)``."""
