"""The studies beyond the paper."""
