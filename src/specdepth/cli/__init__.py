"""The ``specdepth`` command: thin wrappers that parse arguments and call the stages."""
