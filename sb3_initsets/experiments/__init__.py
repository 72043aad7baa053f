"""The paper's experiments as library functions (each also reachable from the ``initsets`` CLI)."""
