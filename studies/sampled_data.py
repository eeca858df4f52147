"""python -m studies.sampled_data: sampled-data control (studies.paper.sampled_data)."""

from studies.paper.sampled_data import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
