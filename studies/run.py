"""python -m studies.run: your own scenario (studies.beyond.run)."""

from studies.beyond.run import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
