"""Studies: several profiles over seeds, their statistics and the report that compares them."""
