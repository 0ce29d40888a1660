"""Names of the reproducible targets (kept apart so the command line imports no plotting)."""

TARGETS: tuple[str, ...] = ("fig2", "fig3", "fig4", "fig5", "movies", "all")
