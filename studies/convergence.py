"""python -m studies.convergence: the convergence study (studies.beyond.convergence)."""

from studies.beyond.convergence import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
