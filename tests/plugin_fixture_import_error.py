"""A plug-in module whose import fails (tests/unit/test_controller_protocol.py)."""

raise RuntimeError("this plug-in cannot be imported")
