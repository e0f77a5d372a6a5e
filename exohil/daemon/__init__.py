"""The control daemon: its deterministic core, protocol sessions and real-time shell."""
