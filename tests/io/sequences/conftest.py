"""Fixtures of the sequence tests (bag builders live in _seqbags.py)."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture
def rng():
    return np.random.default_rng(7)
