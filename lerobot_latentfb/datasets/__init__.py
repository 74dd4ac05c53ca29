"""Dataset producers (tasks side): synthetic systems, expert collection. They never import the policy."""
