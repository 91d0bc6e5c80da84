"""Sources: one module per input format, each yielding a ``Demonstration``."""

#: Stage version per source kind; bump when a reader's output changes for the same input.
STAGE_VERSIONS = {"animator": 1, "tcdm": 2, "adroit": 1, "grab": 1}
