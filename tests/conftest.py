"""Shared fixtures: headless plotting and a fixed torch thread count for repeatable speed."""

from __future__ import annotations

import os

os.environ.setdefault("MPLBACKEND", "Agg")
