"""mmcsim.control package."""
