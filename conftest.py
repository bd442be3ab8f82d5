"""Loads the workspace's shared test plugin (tests/fixtures/robocap_testing, on pytest's pythonpath)."""

pytest_plugins = ("robocap_testing.plugin",)
