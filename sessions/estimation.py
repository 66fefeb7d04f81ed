"""Choosing the skill estimator for a session from its configuration.

PLACEHOLDER until issue #3 lands: no estimator is built yet, so /estimates stays empty.
"""
from __future__ import annotations


def make_estimator(config):
    """The configured estimator, or None. PLACEHOLDER: always None until the particle filter lands."""
    return None
