"""Sources: one module per input format, each yielding a ``Demonstration``."""
