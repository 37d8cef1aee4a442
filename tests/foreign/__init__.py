"""An independent "foreign rig" simulator of steering logs, for testing the pipeline on logs
it did not make (:mod:`tests.foreign.simulator`), and its tests."""
