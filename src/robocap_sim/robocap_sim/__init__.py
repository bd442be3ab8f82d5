"""robocap_sim: a pybullet HSR-like home robot performing five household actions."""
