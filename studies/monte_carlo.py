"""python -m studies.monte_carlo: the Monte Carlo study (studies.beyond.monte_carlo)."""

from studies.beyond.monte_carlo import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
