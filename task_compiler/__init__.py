"""task-compiler: turn demonstrations of hand-object manipulation into dexterous robot tasks.

The package is a staged compiler (see docs/architecture in the README):
sources -> objects -> robots/retarget -> plan -> bundle, with ``runtime`` and
``train`` reading bundles only.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
