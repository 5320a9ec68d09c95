"""One module per ``servonav`` subcommand: each exposes ``run(args) -> int``."""
