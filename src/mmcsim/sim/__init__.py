"""mmcsim.sim package."""
