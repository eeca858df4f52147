"""python -m studies.fixed_time: the fixed-time study (studies.paper.fixed_time)."""

from studies.paper.fixed_time import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
