"""python -m studies.past_condition: drawn disturbances past the observer's
condition against brute force (studies.beyond.past_condition)."""

from studies.beyond.past_condition import main

__all__ = ["main"]

if __name__ == "__main__":
    main()
