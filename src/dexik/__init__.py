"""dexik: task-priority inverse kinematics for multi-fingered dexterous manipulation."""

from __future__ import annotations

__version__ = "0.1.0"
