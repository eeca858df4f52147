"""python -m studies.verify: the brute-force check (studies.beyond.verify)."""

from studies.beyond.verify import main

__all__ = ["main"]

if __name__ == "__main__":
    main()
