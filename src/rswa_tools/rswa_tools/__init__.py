"""rswa tools: the `rswa` command line and what it runs (launch, experiments, benches, monitor); its
reports and plots come from rswa_analysis."""
