"""The simulated participant as a glove source."""
import time

import numpy as np

from core.calibration import calibrate
from hardware.simulated import SimulatedParticipant
from hardware.source import Task
from sessions.resources import load_postures, load_preset


def participant(seed=0, realtime=False):
    return SimulatedParticipant(load_preset("default"), load_postures(), seed=seed, realtime=realtime)


def calibrated(p):
    samples, labels = [], []
    for name in p.postures:
        p.set_task(Task("calibration", posture=name))
        frames = [p.read(1.0) for _ in range(100)]
        samples += [f.q for f in frames[50:]]
        labels += [name] * 50
    m = calibrate(np.array(samples), labels)
    p.set_mapping(m)
    return m


def test_frames_are_20_angles_at_100_hz_and_repeat_for_a_seed():
    a, b, c = participant(1), participant(1), participant(2)
    fa = [a.read(1.0) for _ in range(50)]
    fb = [b.read(1.0) for _ in range(50)]
    fc = [c.read(1.0) for _ in range(50)]
    assert all(f.q.shape == (20,) for f in fa)
    np.testing.assert_allclose(np.diff([f.t for f in fa]), 0.01)
    assert all(np.array_equal(x.q, y.q) for x, y in zip(fa, fb))
    assert not np.array_equal(fa[-1].q, fc[-1].q)


def test_calibration_postures_are_formed_and_held():
    p = participant()
    p.set_task(Task("calibration", posture="L"))
    frames = [p.read(1.0) for _ in range(200)]
    held = np.array([f.q for f in frames[60:]])
    target = p.postures["L"]
    # tremor 0.012 and glove noise 0.003 rad around the posture
    np.testing.assert_allclose(held.mean(0), target, atol=4 * 0.0124 / np.sqrt(len(held)) + 1e-3)
    assert 0.010 < held.std(0).mean() < 0.015


def test_training_moves_the_cursor_to_the_target_once_the_mapping_is_known():
    p = participant(3)
    m = calibrated(p)
    p.w_hat = m.W.copy()  # a participant who already knows the mapping
    p.set_task(Task("familiarization"))
    for _ in range(100):
        p.read(1.0)
    p.set_task(Task("training", target=(4.5, 4.5), trial_start=True))
    xs = np.array([m.cursor(p.read(1.0).q) for _ in range(400)])
    assert np.linalg.norm(xs[-20:].mean(0) - [4.5, 4.5]) < 0.3
    np.testing.assert_allclose(p.x, m.cursor(p.q), atol=1e-9)  # model cursor = mapping of its hand


def test_realtime_paces_frames_at_100_hz():
    p = participant(realtime=True)
    p.start()
    t = time.monotonic()
    frames = [p.read(1.0) for _ in range(30)]
    wall = time.monotonic() - t
    assert 0.25 <= wall < 3.0  # paced (never faster than real time); the bound above only catches a stall
    assert frames[-1].t == 0.29
