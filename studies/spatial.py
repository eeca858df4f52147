"""python -m studies.spatial: the spatial study (studies.beyond.spatial)."""

from studies.beyond.spatial import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
