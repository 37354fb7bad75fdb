"""Perception (Sec. 4.2.2, 5.1-5.2): ARcubes as Drake bodies, the uBot's head camera, AprilTag
features and the aspect-based generalized Hough transform (Algorithm 1).

Layering: depends on ``ubot.plant`` and ``ubot.belief``; nothing below it imports it.
"""
