"""Local linear regression (Algorithms 1 and 2 of the paper) over a bounded sample memory."""

from mbi_cli.llr.model import (
    LLR,
    MEMORY_KINDS,
    ControlStepper,
    reference_step,
    warm_up,
)

__all__ = ["LLR", "MEMORY_KINDS", "ControlStepper", "reference_step", "warm_up"]
