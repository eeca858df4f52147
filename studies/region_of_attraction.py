"""python -m studies.region_of_attraction: the region of attraction of the
bounded robust law with a constant level (studies.beyond.region_of_attraction)."""

from studies.beyond.region_of_attraction import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
