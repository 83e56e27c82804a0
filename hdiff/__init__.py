"""hdiff."""
