"""mmcsim.studies package."""
