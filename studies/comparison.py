"""python -m studies.comparison: the comparison study (studies.paper.comparison)."""

from studies.paper.comparison import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
