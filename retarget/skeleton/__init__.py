"""Skeleton input: readers, the canonical body frame, cleaning, segmentation."""

from retarget.skeleton.demonstration import (
    CANONICAL_JOINTS,
    REQUIRED_ARM_JOINTS,
    Demonstration,
    Repair,
    Segment,
)

__all__ = ["CANONICAL_JOINTS", "REQUIRED_ARM_JOINTS", "Demonstration", "Repair", "Segment"]
