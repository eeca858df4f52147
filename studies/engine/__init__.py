"""The run engine and store, and what every study shares."""
