"""The builtin plugins of swarmbus, registered through the same entry-point group as third-party ones."""
