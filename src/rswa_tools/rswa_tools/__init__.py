"""rswa tools: the `rswa` command line over rswa_runner (runs, experiments) and rswa_analysis (reports,
plots), with the benches, the monitor, topic tools and the Foxglove bridge."""
