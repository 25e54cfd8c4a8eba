"""Fake unitree_sdk2py: records what the product calls (see tests/fakes/README.md)."""
