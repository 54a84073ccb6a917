"""mmcsim.plant package."""
