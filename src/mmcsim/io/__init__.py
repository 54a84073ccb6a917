"""mmcsim.io package."""
