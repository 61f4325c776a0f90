"""The high-level planner: labelling rules, data collection, network and supervised training."""
