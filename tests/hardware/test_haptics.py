"""Haptics stay inert until the DK1's haptic encoding is verified."""
import pytest

from hardware.dk1.haptics import Haptics, InertHaptics
from hardware.errors import GloveError


def test_inert_haptics_send_nothing_and_say_why():
    haptics: Haptics = InertHaptics()
    assert haptics.verified is False and "not verified" in haptics.reason
    assert haptics.force_feedback([0.0, 0.5, 1.0, 0.2, 0.0]) is False
    assert haptics.buzz([1.0] * 5, 0.1) is False


@pytest.mark.parametrize("levels", [[0.5] * 4, [0.5, 0.5, 0.5, 0.5, 1.5], [-0.1] * 5])
def test_bad_levels_are_refused(levels):
    with pytest.raises(GloveError, match="5 levels between 0 and 1"):
        InertHaptics().force_feedback(levels)


def test_buzz_needs_a_positive_duration():
    with pytest.raises(GloveError, match="positive seconds"):
        InertHaptics().buzz([0.1] * 5, 0.0)
