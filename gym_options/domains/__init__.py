"""Built-in options domains, one module each (imported lazily by gymnasium's registry)."""
