"""Every benchmark of the explorer."""
