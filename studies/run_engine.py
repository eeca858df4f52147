"""python -m studies.run_engine: the run engine's overhead (studies.engine.overhead)."""

from studies.engine.overhead import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
