"""python -m studies.reproduce: the main job (studies.paper.reproduce)."""

from studies.paper.reproduce import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
