"""The application layer: the `hexapod` command line and what it runs (daemon, check, bring-up, calibrate, demo)."""
