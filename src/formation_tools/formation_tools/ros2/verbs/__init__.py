"""One module per verb group; each has ``register(subparsers)``."""
