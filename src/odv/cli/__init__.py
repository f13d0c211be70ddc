"""The ``odv`` command line. Each subcommand module registers itself and imports heavy
dependencies only when it runs, so ``odv --help`` stays fast."""
