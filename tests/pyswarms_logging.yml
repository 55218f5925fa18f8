# The logging configuration pyswarms' Reporter loads in the tests (LOG_CFG, set by tests/conftest.py): incremental, so
# it changes nothing. Its default configuration replaces every logging handler (closing them) and writes report.log.
version: 1
incremental: true
