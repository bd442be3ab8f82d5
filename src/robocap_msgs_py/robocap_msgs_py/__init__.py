"""Shared pieces of the robocap graph: topic names, QoS profiles, joint order, message conversion."""
