"""The test suite (a package, so that ``tests.*`` imports resolve here first, before any
``tests`` package that a dependency installs)."""
