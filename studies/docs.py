"""python -m studies.docs: the pages' tables (studies.engine.docs)."""

from studies.engine.docs import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
