"""rswa launch: where rswa's processes run and how they stop, from one run's nodes to an experiment grid."""
