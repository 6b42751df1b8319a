"""rswa tools: the `rswa` command line and what it runs (launch, experiments, reports, plots, benches, monitor)."""
