"""Glove sources: the SenseGlove DK1, the simulated participant and replays of recordings.

Every source yields :class:`hardware.source.GloveFrame` objects through the same
:class:`hardware.source.GloveSource` interface, so the session runner never knows which it has.
"""
