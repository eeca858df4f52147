"""python -m studies.animate: the animations (studies.beyond.animate)."""

from studies.beyond.animate import main, run

__all__ = ["main", "run"]

if __name__ == "__main__":
    main()
