"""mbi: model-based imitation learning with local linear regression."""

__version__ = "0.1.0"
