"""One module per ``usdbody`` subcommand: NAME, HELP, add_arguments(parser), run(args) -> int."""
