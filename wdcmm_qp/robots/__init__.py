"""The shipped robots: URDF arms and the TOML files that put them on a platform (data, no code; imports nothing).

Loaded by :func:`wdcmm_qp.robot.load_robot` by name (``"wmsdm"``, ``"iiwa7_like"``).
"""
