"""mmcsim.faults package."""
